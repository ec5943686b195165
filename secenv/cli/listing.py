"""``secenv list``: the planners, attackers, defenders, reward terms and commands the registries
know, and the environment ids with their kind (:mod:`secenv.env.ids`)."""

from __future__ import annotations

import argparse

from secenv import registry
from secenv.errors import InputError

KINDS = {
    "planners": registry.planners,
    "attackers": registry.attackers,
    "defenders": registry.defenders,
    "rewards": registry.rewards,
    "commands": registry.commands,
}


#: how each kind of environment id is made
ENV_KINDS = {
    "pettingzoo": "PettingZoo parallel env, secenv.make(ID)",
    "gymnasium": "Gymnasium env, gymnasium.make(ID)",
}


def list_envs() -> None:
    """Every environment id with its kind and what it runs."""
    from secenv.env.ids import env_specs

    specs = env_specs()
    width = max(len(e.id) for e in specs) + 1
    for kind, how in ENV_KINDS.items():
        print(f"envs ({how}):")
        for e in specs:
            if e.kind == kind:
                print(f"  {e.id:<{width}} {kind:<11} {e.description}")


class Listing:
    help = (
        "list the registered planners, attackers, defenders, reward terms and commands, and "
        "the environment ids (envs)"
    )

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "kind", nargs="?", choices=sorted([*KINDS, "envs"]), help="only this kind"
        )

    def run(self, args: argparse.Namespace) -> int:
        for kind, reg in KINDS.items():
            if args.kind not in (None, kind):
                continue
            print(f"{kind}:")
            width = max([16, *(len(n) + 1 for n in reg.names())])
            for name in reg.names():
                try:
                    about = reg.summary(name)
                except InputError as exc:  # a broken plugin: said so, the others listed
                    about = f"(not available: {exc})"
                print(f"  {name:<{width}} {about}")
        if args.kind in (None, "envs"):
            list_envs()
        return 0


COMMAND = Listing()

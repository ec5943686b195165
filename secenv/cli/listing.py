"""``secenv list``: the planners, attackers, defenders, reward terms and commands the registries
know."""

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


class Listing:
    help = "list the registered planners, attackers, defenders, reward terms and commands"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("kind", nargs="?", choices=sorted(KINDS), help="only this kind")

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
        return 0


COMMAND = Listing()

"""``secenv record``: one episode of a plan against an attacker, as a GIF or an HTML viewer."""

from __future__ import annotations

import argparse

from secenv import registry
from secenv.errors import InputError


class Record:
    help = "record one episode: an animated GIF or a self-contained HTML viewer"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("plan", help="a plan file or the name of a shipped plan")
        parser.add_argument(
            "--attacker",
            default=None,
            help="an attacker as secenv evaluate --attackers takes one: a name of "
            "secenv.registry.attackers (secenv list attackers; default: the first of the "
            "scripted ones, oracle), ppo:RUN for a model trained on this plan, "
            "generalist:RUN, or a package.module:factory reference",
        )
        parser.add_argument(
            "--defender",
            default="assign",
            help=f"the robots' policy, from {', '.join(registry.defenders.names())} or a "
            "package.module:factory reference (default assign)",
        )
        parser.add_argument("--seed", type=int, default=0, help="the episode's seed")
        parser.add_argument(
            "--out",
            "-o",
            default="episode.html",
            help="episode.gif (animation) or episode.html (viewer: plan, paths, windows, "
            "alarms, a timeline slider; one file, no network)",
        )
        parser.add_argument(
            "--frames", type=int, default=60, help="most frames of a GIF (default 60)"
        )

    def run(self, args: argparse.Namespace) -> int:
        from secenv.cli.common import default_attackers
        from secenv.outputs import check_file
        from secenv.viz.recording import SUFFIXES, record

        check_file(args.out, SUFFIXES, "episode file (--out)")
        if args.seed < 0:
            raise InputError(f"--seed must be >= 0, got {args.seed}")
        if args.frames < 2:
            raise InputError(f"--frames must be at least 2, got {args.frames}")
        if not callable(registry.defenders.get(args.defender)):  # fails before any work
            raise InputError(f"--defender {args.defender!r} is not a factory plan -> policy")
        attacker = args.attacker
        if attacker is None:
            names = default_attackers()
            if not names:
                raise InputError("no attacker is registered: give --attacker")
            attacker = names[0]
        try:
            path = record(
                args.plan,
                attacker,
                seed=args.seed,
                out=args.out,
                defender=args.defender,
                max_frames=args.frames,
            )
        except (ValueError, TypeError) as exc:
            if isinstance(exc, InputError):
                raise
            # an attacker or defender that breaks its contract (they come from the user)
            raise InputError(f"recording stopped: {exc}") from exc
        print(f"wrote {path}")
        return 0


COMMAND = Record()

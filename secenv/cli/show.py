"""``secenv show``: draw a scenario or a plan, with its audited windows."""

from __future__ import annotations

import argparse

from secenv.cli.common import load_any
from secenv.outputs import IMAGE_SUFFIXES, check_file
from secenv.plan import Plan


class Show:
    help = "draw a scenario or a plan (with its audited windows)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("target", help="scenario or plan: a file, or the name of a shipped one")
        parser.add_argument("-o", "--output", default="secenv.png", help="image file to write")
        parser.add_argument("--no-windows", action="store_true", help="do not draw window regions")

    def run(self, args: argparse.Namespace) -> int:
        from secenv.security import audit
        from secenv.viz.plotting import figure

        check_file(args.output, IMAGE_SUFFIXES, "image file (-o)")
        obj = load_any(args.target)
        report = audit(obj) if isinstance(obj, Plan) and not args.no_windows else None
        out = figure(obj, args.output, report)
        print(f"wrote {out}")
        return 0


COMMAND = Show()

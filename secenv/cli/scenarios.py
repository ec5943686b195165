"""``secenv scenarios``: the shipped scenarios and plans."""

from __future__ import annotations

import argparse

from secenv.cli.common import PLAN_DIR
from secenv.scenario import CONFIG_DIR, SCENARIO_DIR, load_scenario


class Scenarios:
    help = "list shipped scenarios and plans"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        del parser

    def run(self, args: argparse.Namespace) -> int:
        del args
        for p in sorted(SCENARIO_DIR.glob("*.yaml")):
            sc = load_scenario(p)
            print(f"{sc.name:<24} {sc.description}")
        for p in sorted(PLAN_DIR.glob("*.*")):
            print(f"plan: {p.relative_to(CONFIG_DIR.parent)}")
        return 0


COMMAND = Scenarios()

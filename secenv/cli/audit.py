"""``secenv audit``: the security audit of a plan, and certificates of run-time deviations."""

from __future__ import annotations

import argparse
from pathlib import Path

from secenv.cli.common import load_any
from secenv.errors import EXIT_NOT_SECURE, InputError
from secenv.outputs import atomic_write_text, check_file, dumps
from secenv.plan import Plan


def _deviation(spec: str):
    from secenv.runtime import Deviation

    parts = spec.split(",")
    try:
        if len(parts) != 4:
            raise ValueError
        return Deviation(parts[0], int(parts[1]), int(parts[2]), parts[3])
    except ValueError:
        raise InputError(
            f"--deviation {spec!r}: expected ROBOT,T_DEPART,T_REGROUP,VERIFIER "
            "(e.g. robot_1_2,4,12,robot_1_1)"
        ) from None


class Audit:
    help = "audit a plan (and run-time deviations); exit status 1 when it is not secure"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument("plan", help="plan file, or the name of a shipped plan")
        parser.add_argument("--json", help="also write the full report as JSON here")
        parser.add_argument(
            "--deviation",
            action="append",
            metavar="ROBOT,T_DEPART,T_REGROUP,VERIFIER",
            help="also certify this deviation for an online task on the realized chain "
            "(repeatable; exit status 1 when not certified)",
        )

    def run(self, args: argparse.Namespace) -> int:
        from secenv.runtime import certify
        from secenv.security import audit

        if args.json:
            check_file(args.json, (".json",), "report file (--json)")
        obj = load_any(args.plan)
        if not isinstance(obj, Plan):
            raise InputError(f"{args.plan} is a scenario, not a plan")
        devs = [_deviation(spec) for spec in args.deviation or []]
        report = audit(obj)
        print(report.table())
        cert = None
        if devs:
            cert = certify(obj, devs)
            print()
            print("run-time deviations (realized chains):")
            print(cert.table())
        if args.json:
            data = report.to_dict()
            if cert is not None:
                data["deviations"] = {
                    "certified": cert.certified,
                    "requested": [d.to_dict() for d in devs],
                    "problems": cert.problems,
                    "unsafe": [
                        {"first": w.first.label(), "second": w.second.label(), "status": w.status}
                        for w in cert.unsafe
                    ],
                }
            atomic_write_text(Path(args.json), dumps(data, indent=1))
            print(f"wrote {args.json}")
        return 0 if report.secure and (cert is None or cert.certified) else EXIT_NOT_SECURE


COMMAND = Audit()

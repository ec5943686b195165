"""``secenv warmup``: compile every numba kernel once, so that the first real run does not."""

from __future__ import annotations

import argparse


class Warmup:
    help = "compile the numba kernels into their on-disk cache (make venv runs it once)"
    epilog = (
        "A fresh install compiles the kernels on first use, in every worker of a pool "
        "(secenv evaluate: about a minute); this does it once, in this process "
        "(secenv.warmup.warm), and later processes load the cache."
    )

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        del parser

    def run(self, args: argparse.Namespace) -> int:
        del args
        from secenv.warmup import cache_dirs, warm

        report = warm()
        kernels = sum(1 for s in report.signatures.values() if s)
        print(
            f"warmed {report.compiled} signatures of {kernels} kernels in {report.seconds:.1f} s; "
            f"cache: {', '.join(dict.fromkeys(cache_dirs()))}"
        )
        return 0


COMMAND = Warmup()

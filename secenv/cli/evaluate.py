"""``secenv evaluate``: the plans x attackers matrix over seeded episodes."""

from __future__ import annotations

import argparse
from pathlib import Path

from secenv import registry
from secenv.cli.common import (
    attacker_factories,
    default_attackers,
    load_any,
    plan_names,
    run_matrix,
)
from secenv.errors import InputError, short_repr
from secenv.outputs import OutputError, atomic_write_text, check_dir, run_folder
from secenv.plan import Plan, PlanError


class Evaluate:
    help = "plans x attackers matrix over seeded episodes"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "plans", nargs="*", help="plan files or names of shipped plans (or --suite)"
        )
        parser.add_argument(
            "--suite",
            default=None,
            help="a suite of generated worlds instead of plans: a name of configs/suites "
            "(small-50, mixed-40, admm-20, flow-20) or a suite file; adds rows pooled over the "
            "worlds",
        )
        parser.add_argument(
            "--cache",
            default="runs/cache/worlds",
            help="where a suite's generated plans are kept (made once, by digest)",
        )
        parser.add_argument(
            "--examples",
            action=argparse.BooleanOptionalAction,
            default=None,
            help="an example figure and GIF per cell (default: yes for plans, no for a suite)",
        )
        parser.add_argument(
            "--attackers",
            default=None,
            help="comma-separated names of secenv.registry.attackers (default: every one that "
            "needs no argument; secenv list attackers), NAME:PATH for a trained family "
            "(ppo:PATH, one per plan, checked against the plan digest; generalist:PATH, any "
            "plan) or package.module:factory references",
        )
        parser.add_argument("--episodes", type=int, default=1000, help="episodes per cell")
        parser.add_argument("--seed", type=int, default=0, help="first episode seed")
        parser.add_argument("--out", default="runs/evaluate", help="output folder")
        parser.add_argument(
            "--defender",
            default="assign",
            help=f"the robots' policy, from {', '.join(registry.defenders.names())} or a "
            "package.module:factory reference (default assign: online tasks, Ch. 6)",
        )
        parser.add_argument(
            "--backend",
            choices=["process", "ray", "serial"],
            default="process",
            help="process: local process pool (default); ray: Ray tasks (pip install -e "
            "'.[ray]'; a local Ray unless ray.init(address=...) ran first); serial: this "
            "process (names registered in this process only work here)",
        )
        parser.add_argument(
            "--workers",
            type=int,
            default=None,
            help="worker processes / Ray CPUs (default: all CPUs; with the process backend, "
            "this process for a matrix of fewer than 20,000 episodes in all, where a pool costs "
            "more to start than it saves; 1: no pool)",
        )

    def run(self, args: argparse.Namespace) -> int:
        from secenv.evaluate.backends import MAX_EPISODES, MAX_SEED

        check_dir(args.out, "output folder (--out)")
        if args.episodes < 1:
            raise InputError(f"--episodes must be at least 1, got {args.episodes}")
        if args.episodes > MAX_EPISODES:
            raise InputError(
                f"--episodes must be at most {MAX_EPISODES:,} per cell, got "
                f"{short_repr(args.episodes)}"
            )
        if args.workers is not None and args.workers < 1:
            raise InputError(f"--workers must be at least 1, got {args.workers}")
        if args.seed < 0:
            raise InputError(
                f"--seed must be >= 0 (episode seeds are SEED, SEED + 1, ...), got {args.seed}"
            )
        if args.seed + args.episodes - 1 > MAX_SEED:
            raise InputError(
                f"--seed + --episodes - 1 must be at most {MAX_SEED} (episode seeds are SEED, "
                f"SEED + 1, ...), got {short_repr(args.seed + args.episodes - 1)}"
            )
        if args.attackers is None:
            names = default_attackers()
        else:
            names = [n.strip() for n in args.attackers.split(",") if n.strip()]
        if not names:
            raise InputError(
                f"--attackers: no attacker named; known: {', '.join(registry.attackers.names())}"
            )
        if not callable(registry.defenders.get(args.defender)):  # fails before any work
            raise InputError(f"--defender {args.defender!r} is not a factory plan -> policy")
        if bool(args.plans) == (args.suite is not None):
            raise InputError("give plans or --suite NAME, not both and not neither")
        with run_folder(args.out, "output folder (--out)"):  # one run writes it at a time
            return self._run(args, names)

    def _run(self, args: argparse.Namespace, names: list[str]) -> int:
        suite = None
        if args.suite is not None:
            from tqdm import tqdm

            from secenv.suites import load_suite, suite_plans

            suite = load_suite(args.suite)
            with tqdm(total=len(suite), desc=f"worlds of {suite.name}", unit="world") as bar:
                plans = suite_plans(suite, args.cache, progress=lambda _name: bar.update(1))
        else:
            plans = {}
            for name, target in zip(plan_names(args.plans), args.plans, strict=True):
                obj = load_any(target)
                if not isinstance(obj, Plan):
                    raise PlanError(f"{target!r} is a scenario, not a plan")
                plans[name] = obj
        factories = attacker_factories(names, plans)
        examples = suite is None if args.examples is None else args.examples
        try:
            cells = run_matrix(
                plans,
                factories,
                args.episodes,
                args.seed,
                Path(args.out),
                args.backend,
                args.workers,
                args.defender,
                examples,
            )
        except OutputError:  # an output that cannot be written: its own one line
            raise
        except (ValueError, TypeError) as exc:
            # a factory, policy or defender that breaks its contract (they come from the
            # user): one line, exit 2, as any bad input
            raise InputError(f"evaluation stopped: {exc}") from exc
        if suite is not None:
            from secenv.evaluate.metrics import pooled
            from secenv.evaluate.report import markdown

            table = markdown(pooled(cells, f"{suite.name} ({len(plans)} worlds)"))
            print(f"\npooled over the {len(plans)} worlds of {suite.name}:\n{table}")
            path = Path(args.out) / "aggregate.md"
            atomic_write_text(
                path,
                f"# {suite.name}: {suite.description}\n\nPooled over {len(plans)} worlds, "
                f"{args.episodes} episodes per world and attacker.\n\n{table}",
            )
            print(f"wrote {path}")
        return 0


COMMAND = Evaluate()

"""What several commands share: loading a scenario or plan by name or path, unique plan
names, attackers by name (:data:`secenv.registry.attackers`) and the evaluation run."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from secenv import registry
from secenv.contracts import AttackerFamily
from secenv.errors import InputError
from secenv.inputs import load_yaml
from secenv.plan import Plan, load_plan
from secenv.scenario import (
    CONFIG_DIR,
    SCENARIO_DIR,
    Scenario,
    ScenarioError,
    load_scenario,
)

if TYPE_CHECKING:
    from secenv.evaluate.backends import Backend

PLAN_DIR = CONFIG_DIR / "plans"


#: the suffixes of a scenario or plan file
SUFFIXES = (".yaml", ".yml", ".json")


def shipped_targets() -> dict[str, Path]:
    """Every shipped plan and scenario by name (a plan first where both have the name)."""
    out: dict[str, Path] = {}
    for folder in (PLAN_DIR, SCENARIO_DIR):
        for p in sorted(folder.iterdir()):
            if p.suffix in SUFFIXES:
                out.setdefault(p.stem, p)
    return out


def resolve_target(name_or_path: str | Path) -> Path:
    """The file a command-line target names, from any working directory and from an installed
    package: a file that exists (it wins over a shipped one of the same name); a path of the
    shipped data as ``secenv scenarios`` prints it (``configs/plans/thesis_4_5_1_naive.yaml``,
    ``configs/scenarios/thesis_4_5_1.yaml``); or the name of a shipped plan or scenario, with or
    without its suffix (``thesis_4_5_1_naive``, ``thesis_4_5_1``)."""
    p = Path(name_or_path)
    try:
        if p.is_file():
            return p
        if p.exists():
            raise InputError(f"{str(name_or_path)!r} is not a file (a scenario or plan file)")
    except OSError as e:  # a name the system cannot look up (too long, say)
        raise InputError(f"cannot read {str(name_or_path)!r}: {e.strerror or e}") from e
    if not p.is_absolute():
        if p.parts[:1] == ("configs",) and len(p.parts) > 1:
            shipped = CONFIG_DIR.joinpath(*p.parts[1:])
            if shipped.is_file():
                return shipped
        elif len(p.parts) == 1:
            targets = shipped_targets()
            stem = p.stem if p.suffix in SUFFIXES else p.name
            if stem in targets and (p.suffix in ("", targets[stem].suffix)):
                return targets[stem]
    if p.is_absolute() or (len(p.parts) > 1 and p.parts[0] != "configs"):
        raise InputError(f"cannot read {str(name_or_path)!r}: no such file")
    names = shipped_targets()
    plans = [n for n, q in names.items() if q.parent == PLAN_DIR]
    scenarios = [n for n, q in names.items() if q.parent == SCENARIO_DIR]
    raise InputError(
        f"no file, shipped plan or shipped scenario named {str(name_or_path)!r} (shipped plans: "
        f"{', '.join(plans)}; scenarios: {', '.join(scenarios)}; secenv scenarios lists them)"
    )


def load_any(name_or_path: str | Path) -> Scenario | Plan:
    """A scenario or a plan, from a file or a shipped one (:func:`resolve_target`): a file of
    the shipped plans or a ``.json`` file is a plan, a file of the shipped scenarios a scenario;
    a YAML file of one's own is a plan when it has ``trajectories``."""
    p = resolve_target(name_or_path)
    if p.parent == PLAN_DIR or p.suffix == ".json":
        return load_plan(p)
    if p.parent == SCENARIO_DIR:
        return load_scenario(p)
    data = load_yaml(p, ScenarioError)
    if isinstance(data, dict) and "trajectories" in data:
        return load_plan(p)
    return Scenario.from_dict(data, source=str(p))


def plan_names(targets: Sequence[str]) -> list[str]:
    """Unique row names for plans given as files or names: the file stem, with as many parent
    folders as it takes to tell two apart (``a/plan`` and ``b/plan``)."""
    parts = [Path(t).with_name(Path(t).name.split(".")[0]).parts for t in targets]
    depth = 1
    while True:
        names = ["/".join(p[-depth:]) for p in parts]
        if len(set(names)) == len(names) or depth > max(len(p) for p in parts):
            break
        depth += 1
    seen: dict[str, int] = {}
    out = []
    for n in names:  # the same file given twice: numbered
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}#{seen[n]}")
    return out


#: the scripted attackers first, in this order, when they are registered
PREFERRED = ("oracle", "bold", "random", "honest")


def default_attackers() -> list[str]:
    """Every registered attacker that needs no argument (the families, ``ppo:PATH``, do):
    :data:`PREFERRED` first, then the others by name."""
    names = [n for n in registry.attackers.names() if not _is_family(registry.attackers.get(n))]
    return [n for n in PREFERRED if n in names] + [n for n in names if n not in PREFERRED]


def _is_family(obj: Any) -> bool:
    return isinstance(obj, AttackerFamily) and not callable(obj)


def _split(spec: str) -> tuple[str, str | None]:
    """``NAME``, ``FAMILY:ARG``, ``pkg.mod:attr`` or ``pkg.mod:Family:ARG`` as
    ``(name or reference, argument or None)``."""
    head, sep, rest = spec.partition(":")
    if not sep:
        return spec, None
    if head in registry.attackers:  # a registered family and its argument
        return head, rest
    attr, sep, arg = rest.partition(":")
    return f"{head}:{attr}", arg if sep else None


def attacker_factories(
    names: Sequence[str], plans: Mapping[str, Plan] | None = None
) -> dict[str, Callable[[Plan], Any]]:
    """Attacker factories by column name, from :data:`secenv.registry.attackers`: a name, a
    family with its argument (``ppo:PATH``, repeatable: one column) or a
    ``package.module:factory`` reference (``package.module:Family:ARG`` for a family)."""
    out: dict[str, Any] = {}
    family_args: dict[str, list[str]] = {}
    for n in names:
        name, arg = _split(n)
        obj = registry.attackers.get(name)
        if arg is not None:
            if not _is_family(obj):
                raise InputError(f"attacker {name!r} takes no argument (got {n!r})")
            family_args.setdefault(name, []).append(arg)
            out.setdefault(name, obj)  # keeps the column order
        elif _is_family(obj):
            raise InputError(f"attacker {n!r} needs an argument: {n}:PATH ({obj.summary})")
        elif not callable(obj):
            raise InputError(f"attacker {n!r} is not a factory plan -> policy: {obj!r}")
        else:
            out[n] = obj
    for name, args in family_args.items():
        out[name] = out[name].factory(args, plans or {})
    return out


def run_matrix(
    plans: dict[str, Plan],
    factories: dict,
    episodes: int,
    seed: int,
    out: Path,
    backend: Backend = "process",
    workers: int | None = None,
    defender: str = "assign",
    examples: bool = True,
) -> list:
    """The plans x attackers evaluation with a progress bar, its table and its report
    (``examples``: with an example figure and GIF per cell); returns the cells."""
    import time

    from tqdm import tqdm

    from secenv.evaluate import evaluate, markdown, matrix_workers, write_report
    from secenv.evaluate.backends import HONEST

    cells_of = len(plans) * (len(factories) + (HONEST not in factories))  # honest: added
    n = matrix_workers(backend, workers, cells_of * episodes)
    where = "in this process" if backend == "serial" or n == 1 else f"{backend}, {n} workers"
    bar = tqdm(total=len(plans) * len(factories), desc=f"evaluate ({where})", unit="cell")

    def progress(cell) -> None:
        bar.update(1)
        bar.set_postfix(plan=cell.plan, attacker=cell.attacker)

    cells = evaluate(
        plans,
        factories,
        episodes=episodes,
        seed=seed,
        progress=progress,
        backend=backend,
        workers=n,
        defender=defender,
    )
    bar.close()
    print(markdown(cells))
    start = time.perf_counter()
    files = write_report(cells, out, examples, workers=1 if backend == "serial" else n)
    print(
        f"wrote {', '.join(str(p) for p in files[:3])} and {len(files) - 3} example figures "
        f"in {out / 'examples'} ({time.perf_counter() - start:.1f} s)"
    )
    return cells

"""docs/extending.md runs as written: its Python blocks, in order, in an empty folder. They
register a toy planner, attacker and defender through the public contracts and run them
through ``secenv plan`` and ``secenv evaluate``."""

import re

import pytest

from secenv import registry
from tests.conftest import ROOT

DOC = ROOT / "docs" / "extending.md"


def _blocks() -> list[str]:
    """The Python blocks, each padded with blank lines so that tracebacks give the line of
    the document."""
    text = DOC.read_text()
    return [
        "\n" * text[: m.start(1)].count("\n") + m.group(1)
        for m in re.finditer(r"```python\n(.*?)```", text, flags=re.S)
    ]


def test_the_extension_guide_runs(tmp_path, monkeypatch):
    blocks = _blocks()
    assert len(blocks) >= 5
    monkeypatch.chdir(tmp_path)
    names = {}
    try:
        for code in blocks:
            exec(compile(code, str(DOC), "exec"), names)
        assert "straight-lines" in registry.planners
        assert "rush-north" in registry.attackers and "slow-down" in registry.defenders
    finally:
        registry.planners.unregister("straight-lines")
        registry.attackers.unregister("rush-north")
        registry.defenders.unregister("slow-down")


def test_a_broken_contract_is_refused_with_a_clear_error():
    from secenv.env import BatchedEnv

    registry.defenders.register("broken", lambda plan: object())
    try:
        with pytest.raises(ValueError, match="DefenderPolicy"):
            BatchedEnv(defender="broken")
    finally:
        registry.defenders.unregister("broken")


def test_the_library_imports_nothing_from_baselines():
    """Layers point one way: secenv never imports baselines (statically, and at run time with
    the default defender and every built-in command's parser)."""
    import ast
    import subprocess
    import sys

    offenders = []
    for path in (ROOT / "secenv").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                mods = [node.module]
            offenders += [
                f"{path.relative_to(ROOT)}: {m}" for m in mods if m.split(".")[0] == "baselines"
            ]
    assert not offenders, offenders
    code = (
        "import sys, secenv\n"
        "env = secenv.parallel_env(); env.reset(seed=0)\n"
        "env.step({a: env.action_space(a).sample() for a in env.agents})\n"
        "loaded = sorted(m for m in sys.modules if m.split('.')[0] == 'baselines')\n"
        "assert not loaded, loaded\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120)


def test_registry_lookup_order_and_errors():
    """This process's registrations win over entry points; references resolve; errors name
    what is known."""
    from secenv.errors import InputError
    from secenv.registry import Registry, resolve

    reg = Registry("thing", "secenv.attackers")  # the attackers' entry points as installed
    assert "oracle" in reg and reg.get("oracle").__name__ == "OracleAttacker"
    reg.register("oracle", object)
    assert reg.get("oracle") is object  # a local registration wins
    reg.unregister("oracle")
    assert reg.get("oracle").__name__ == "OracleAttacker"
    assert reg.get("secenv.errors:InputError") is InputError
    for bad, message in [
        ("nope", "unknown thing 'nope'; known: "),
        ("no_such_module_xyz:thing", "cannot import"),
        ("secenv.errors:Nothing", "has no attribute"),
    ]:
        with pytest.raises(InputError, match=message):
            reg.get(bad)
    with pytest.raises(InputError, match="not a reference"):
        resolve("secenv.errors")
    with pytest.raises(ValueError, match="without ':'"):
        reg.register("a:b", object)
    with pytest.raises(ValueError, match="exactly one"):
        reg.register("x")


def test_attackers_by_name_family_and_reference(tmp_path):
    """Every spelling of ``--attackers``: a name, a family with its argument, a reference to a
    factory, a reference to a family with its argument; and through ``secenv evaluate``."""
    from baselines.attackers.policies import HonestAttacker
    from baselines.attackers.registered import PPOFamily
    from secenv.cli import main
    from secenv.cli.common import _split, attacker_factories
    from secenv.errors import InputError

    assert _split("oracle") == ("oracle", None)
    assert _split("ppo:runs/a") == ("ppo", "runs/a")
    assert _split("a.b:C") == ("a.b:C", None)
    assert _split("a.b:C:runs/a") == ("a.b:C", "runs/a")
    ref = "baselines.attackers.policies:HonestAttacker"
    assert attacker_factories([ref]) == {ref: HonestAttacker}
    for spec in ("ppo:nowhere", "baselines.attackers.registered:PPO:nowhere"):
        with pytest.raises(InputError, match="no trained model"):
            attacker_factories([spec])
    with pytest.raises(InputError, match="takes no argument"):
        attacker_factories(["oracle:x"])
    with pytest.raises(InputError, match="needs an argument"):
        attacker_factories(["baselines.attackers.registered:PPO"])
    assert isinstance(registry.attackers.get("ppo"), PPOFamily)
    argv = [
        "evaluate",
        "thesis_4_5_1_admm",
        "--attackers",
        f"{ref},bold",
        "--episodes",
        "5",
        "--backend",
        "serial",
        "--out",
        str(tmp_path / "e"),
    ]
    assert main(argv) == 0
    assert ref in (tmp_path / "e" / "matrix.csv").read_text()

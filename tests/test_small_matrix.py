"""A small evaluation runs in this process unless workers are asked for (issue 34 item 7: a
pool costs more to start than a small matrix takes; ``benchmarks/cold_start.py``)."""

import secenv.evaluate.backends as backends
from secenv.cli import build_parser, main
from secenv.evaluate import POOL_MIN_EPISODES, evaluate, matrix_workers
from secenv.plan import load_plan
from tests.conftest import ROOT


def test_the_rule():
    cpus = backends.default_workers("process")
    assert matrix_workers("process", None, POOL_MIN_EPISODES - 1) == 1
    assert matrix_workers("process", None, POOL_MIN_EPISODES) == cpus
    assert matrix_workers("process", 3, 10) == 3  # asked for: a pool, however small
    assert matrix_workers("serial", None, 10**6) == cpus  # serial ignores it
    assert matrix_workers("ray", None, 10) == backends.default_workers("ray")


def _no_pool(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a process pool was started")

    monkeypatch.setattr(backends, "executor", refuse)


def test_a_small_default_matrix_starts_no_pool(monkeypatch, tmp_path, capsys):
    _no_pool(monkeypatch)
    from baselines.attackers import OracleAttacker

    (cell,) = evaluate({"p": load_plan("thesis_4_5_1_admm_unsecured")}, {"o": OracleAttacker}, 30)
    assert cell.undetected > 0
    argv = ["evaluate", "thesis_4_5_1_admm_unsecured", "--attackers", "oracle", "--no-examples"]
    assert main([*argv, "--episodes", "20", "--out", str(tmp_path / "out")]) == 0
    assert "evaluate (in this process)" in capsys.readouterr().err
    # asked for, the pool starts (here: refused, an internal error)
    assert main([*argv, "--episodes", "20", "--workers", "2", "--out", str(tmp_path / "o2")]) == 4
    assert "a process pool was started" in capsys.readouterr().err


def test_the_help_and_the_docs_give_the_threshold():
    sub = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    (workers,) = [a for a in sub["evaluate"]._actions if "--workers" in a.option_strings]
    assert f"{POOL_MIN_EPISODES:,} episodes" in workers.help
    assert f"{POOL_MIN_EPISODES:,} episodes" in (ROOT / "docs" / "cli.md").read_text()

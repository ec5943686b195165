from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from secenv.plan import Plan
from secenv.scenario import Scenario


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Tests marked ``first`` (the long ones, mostly waiting on pip) run first, so that under
    ``pytest -n auto`` they overlap the rest instead of trailing it."""
    items.sort(key=lambda item: item.get_closest_marker("first") is None)


# Property tests draw the same examples on every run ("ci", the default), so a suite that
# passed here passes on a clean clone. Two of this project's property tests failed three
# times between them on fresh draws, each time because a reference (cvxpy, dense sampling)
# was less exact than the code under test. Look for new counterexamples with
# `pytest --hypothesis-profile explore` (fresh random draws) and keep them as `@example`s.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, max_examples=500, print_blob=True)
settings.load_profile("ci")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def write(tmp_path):
    """Write text to a file under tmp_path and return its path."""

    def _write(name: str, text: str) -> Path:
        p = tmp_path / name
        p.write_text(text)
        return p

    return _write


STRIP = np.array([[0.4, -1.0], [0.45, -1.0], [0.45, 1.0], [0.4, 1.0]])


def strip_plan(d_max: float) -> Plan:
    """One robot crossing a 5 cm forbidden strip in a single 1 m step (no position inside it)."""
    sc = Scenario.from_dict(
        {
            "name": "strip",
            "bounds": [[-2, -2], [2, 2]],
            "horizon": 1,
            "v_max": 1.0,
            "d_max": d_max,
            "forbidden": [{"name": "F", "vertices": STRIP.tolist()}],
            "teams": [{"start": [0.0, 0.0], "goal": [1.0, 0.0]}],
        }
    )
    return Plan.from_simple(sc, [[[0.0, 0.0], [1.0, 0.0]]])


def tiny_training(**overrides):
    """The default PPO training config shrunk to run in a second or two (tests only)."""
    from dataclasses import replace

    from baselines.attackers.ppo import TrainingConfig

    small = dict(
        timesteps=1024,
        n_envs=16,
        n_steps=32,
        batch_size=256,
        n_epochs=1,
        checkpoint_every=512,
        validation_episodes=0,
    )
    return replace(TrainingConfig.load("default"), **{**small, **overrides})


def raise_in_a_command(monkeypatch: pytest.MonkeyPatch, exc: BaseException) -> None:
    """Make ``secenv scenarios`` raise ``exc`` (the CLI's error handling, tested alone)."""
    import secenv.cli as cli

    def boom(args):
        raise exc

    parser = cli.build_parser

    def patched():
        ap = parser()
        ap._subparsers._group_actions[0].choices["scenarios"].set_defaults(func=boom)
        return ap

    monkeypatch.setattr(cli, "build_parser", patched)

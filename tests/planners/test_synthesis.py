"""Schedule synthesis (``--schedule auto``, issue 33 item 1): the yard with its schedule removed
gets a secure plan with no extra robots, checked by the audit and, independently, by the
brute-force grid attack search of :mod:`tests.brute_force`; the refusals are exit codes of the
contract with one line."""

import numpy as np
import pytest

from baselines.planners.synthesis import (
    SynthesisError,
    SynthesisSettings,
    scenario_without,
    synthesize_schedule,
)
from secenv.cli import main
from secenv.plan import Plan
from secenv.scenario import load_scenario
from secenv.security import audit
from tests.brute_force import grid_attack
from tests.conftest import ROOT
from tests.test_cli import TINY

YARD = ROOT / "examples" / "yard.yaml"


def test_the_yard_without_a_schedule_gets_a_secure_plan_no_brute_force_attack_finds_a_way():
    yard = load_scenario(YARD)
    lines: list[str] = []
    plan = synthesize_schedule(
        scenario_without(yard),
        [],
        SynthesisSettings(time_budget=60.0),
        progress=lambda p: lines.append(p.message),
    )
    syn = plan.metadata["synthesis"]
    assert syn["start"] == [] and syn["coobservations"] == len(syn["schedule"]) >= 2
    assert plan.metadata["schedule"] == [{"teams": [a, b], "t": t} for a, b, t in syn["schedule"]]
    assert lines[-1].startswith(f"synthesis: {syn['coobservations']} co-observations")
    # no extra robots: the scenario's two robots, no flows
    assert plan.robot_ids == ["robot_1_1", "robot_2_1"] and not plan.flows
    assert audit(plan).secure and not plan.check()
    # the independent chain check: a grid search of the monitor's rules finds no undetected
    # intrusion ...
    for rid in plan.robot_ids:
        assert grid_attack(plan, rid, h=0.1) is None, rid
    # ... while the same trajectories without the synthesized co-observations are attacked
    bare = Plan.from_simple(plan.scenario, np.array(plan.trajectories), [])
    assert any(grid_attack(bare, rid, h=0.1) is not None for rid in bare.robot_ids)


def test_a_scenario_of_one_team_cannot_get_co_observations_and_says_so(write):
    one = write(
        "one.yaml",
        TINY.format(T=10, t=5)
        .split("schedule:")[0]
        .replace("  - {start: [0.5, 2.0], goal: [3.5, 2.0]}\n", ""),
    )
    with pytest.raises(SynthesisError, match="has one team, and a co-observation needs two"):
        synthesize_schedule(load_scenario(one), [], SynthesisSettings(time_budget=20.0))


def test_schedule_refusals_are_exit_codes_of_the_contract_with_one_line(tmp_path, write, capsys):
    sc = write("tiny.yaml", TINY.format(T=10, t=5))
    out = str(tmp_path / "p.json")
    # the unsecured planner does not synthesize: bad option, exit 2
    assert (
        main(["plan", str(sc), "--planner", "admm-unsecured", "--schedule", "auto", "-o", out]) == 2
    )
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "--schedule auto synthesizes a schedule for a secure plan" in line
    # a given co-observation the teams cannot meet stays given: proved, exit 2
    far = write("far.yaml", TINY.format(T=10, t=1).replace("[0.5, 2.0]", "[0.5, 2.9]"))
    assert main(["plan", str(far), "--planner", "admm", "--schedule", "auto", "-o", out]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "co-observation 0 (teams 1 and 2 at t = 1)" in line
    # none found in the budget: exit 3, one line, the last trajectories kept
    assert (
        main(
            [
                "plan",
                str(YARD),
                "--planner",
                "admm",
                "--schedule",
                "fresh",
                "--time-budget",
                "0.5",
                "-o",
                out,
            ]
        )
        == 3
    )
    (line, kept) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith("error: schedule synthesis found no secure plan (the time budget")
    assert "p.failed.json" in kept


SIX = ROOT / "configs" / "scenarios" / "thesis_6_6.yaml"


def test_the_start_goes_round_the_regions_a_straight_line_crosses():
    """thesis_6_6's team 2 runs straight through Zone 1's middle (the unsecured ADMM did not
    leave that symmetric start in 90 s); :func:`detour_lines` goes round every region."""
    from baselines.planners.admm.planner import straight_lines
    from baselines.planners.synthesis import detour_lines

    sc = scenario_without(load_scenario(SIX))
    polys = sc.obstacle_polygons() + sc.forbidden_polygons()

    def crossings(X: np.ndarray) -> int:
        return sum(
            bool(poly.segment_hits(X[i, :-1], X[i, 1:])[0].any())
            for i in range(len(X))
            for poly in polys
        )

    assert crossings(straight_lines(sc)) >= 2  # team 2 through zone1, team 3 along zone2
    X = detour_lines(sc)
    assert X is not None and X.shape == straight_lines(sc).shape
    assert crossings(X) == 0
    for i, team in enumerate(sc.teams):
        assert np.allclose(X[i, 0], team.start) and np.allclose(X[i, -1], team.goal)
        steps = np.linalg.norm(np.diff(X[i], axis=0), axis=1)
        assert steps.max() - steps.min() < 0.05  # uniform speed (a corner cuts its chord)
    # the yard's straight lines miss the shed: no detour, the Sec. 3.4 start
    assert detour_lines(load_scenario(YARD)) is None


def test_every_solve_stops_by_its_iterations_so_a_loaded_machine_changes_nothing(
    monkeypatch, write
):
    """Repeatability: each solve of a synthesis runs to its iteration limit
    (:data:`SOLVE_ITERS` per stage), its only clock the rest of the whole budget (a
    backstop), so the rounds do not depend on how fast the machine is while the budget lasts.
    A per-solve wall-clock cap (before: max(30 s, a quarter of the budget)) fails this."""
    from baselines.planners import registered
    from baselines.planners.synthesis import SOLVE_ITERS

    seen: list[tuple[bool, dict]] = []
    cls = type(registered.SECURED)  # (a frozen dataclass: its method is spied on)
    assert type(registered.UNSECURED) is cls
    real = cls.plan

    def spy(self, source, settings=None, progress=None):
        seen.append((self.secured, dict(settings or {})))
        return real(self, source, settings, progress)

    monkeypatch.setattr(cls, "plan", spy)
    budget = 600.0
    tiny = scenario_without(load_scenario(write("tiny.yaml", TINY.format(T=10, t=5))))
    plan = synthesize_schedule(tiny, [], SynthesisSettings(time_budget=budget))
    assert audit(plan).secure
    took = plan.metadata["synthesis"]["time_s"]
    assert [s for s, _ in seen][:2] == [False, True]  # the unsecured start, then secured
    for _, s in seen:
        assert s["max_iter"] == SOLVE_ITERS
        assert s["time_budget"] >= budget - took - 1e-6  # no cap of its own
    # a per-solve clock is still there for whoever asks for one
    seen.clear()
    try:
        synthesize_schedule(
            tiny,
            [],
            SynthesisSettings(time_budget=budget, max_rounds=1, solve_cap=20.0, solve_iters=5),
        )
    except SynthesisError:
        pass  # 5 iterations are not enough: what each solve was given is tested
    assert seen and all(s["time_budget"] <= 20.0 and s["max_iter"] == 5 for _, s in seen)

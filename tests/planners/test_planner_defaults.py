"""The planners' settings have one set of defaults (issue 36 item 4): the ``secenv plan``
options take theirs from the planners' settings tables, and those equal the defaults of the
solver settings they are passed to."""

import argparse
from dataclasses import fields

import pytest

from baselines.planners.admm import ADMMSettings
from baselines.planners.admm.planner import Margins
from baselines.planners.flow import FlowSettings, RRTSettings
from baselines.planners.registered import (
    ADMM_DEFAULTS,
    APMAPF_DEFAULTS,
    FLOW_DEFAULTS,
    ADMMPlanner,
    APMAPFPlanner,
    FlowPlanner,
)


def _defaults(cls) -> dict:
    return {f.name: getattr(cls(), f.name) for f in fields(cls)}


def test_the_tables_equal_the_solver_settings_defaults():
    admm, flow, rrt = _defaults(ADMMSettings), _defaults(FlowSettings), _defaults(RRTSettings)
    for key in ("max_iter", "rho", "time_budget"):
        assert ADMM_DEFAULTS[key] == admm[key], key
    assert ADMM_DEFAULTS["clearance"] is None  # None: Margins' own region margin
    assert Margins().region > 0
    assert {
        "w_t": flow["w_t"],
        "w_c": flow["w_c"],
        "flow_rho": flow["rho"],
        "method": flow["method"],
        "rrt_iterations": rrt["iterations"],
        "seed": rrt["seed"],
    } == FLOW_DEFAULTS
    assert {k: ADMM_DEFAULTS[k] for k in APMAPF_DEFAULTS} == APMAPF_DEFAULTS


@pytest.mark.parametrize(
    ("planner", "table"),
    [
        (ADMMPlanner(secured=True), ADMM_DEFAULTS),
        (FlowPlanner(), {**FLOW_DEFAULTS, **ADMM_DEFAULTS}),
        (APMAPFPlanner(), APMAPF_DEFAULTS),
    ],
    ids=["admm", "flow", "apmapf+admm"],
)
def test_the_command_line_defaults_are_the_tables(planner, table):
    parser = argparse.ArgumentParser()
    ADMMPlanner(secured=True).add_arguments(parser)  # the admm group every planner reads
    if not isinstance(planner, ADMMPlanner):
        planner.add_arguments(parser)
    given = planner.settings_from_args(parser.parse_args([]))
    assert given, "no settings read from the options"
    for key, value in given.items():
        if key == "coobs":  # an appended option starts empty (None), the table's ()
            assert value is None and table[key] == ()
            continue
        assert value == table[key], key

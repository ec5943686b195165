"""The viewer's episode document against the episode and the geometry (no browser)."""

import itertools
import re

import numpy as np
import pytest

from secenv.plan import accepted
from secenv.viz.viewer import episode_data, read_viewer, write_viewer


def gap(p, centre, radius):
    """Distance from points ``p`` ``(M, 2)`` to a disk (0 inside)."""
    return np.maximum(np.linalg.norm(p - np.asarray(centre), axis=-1) - radius, 0.0)


def test_the_document_is_the_episode(deviating_episode):
    ep = deviating_episode
    plan = ep.plan
    data = episode_data(ep)
    assert data["T"] == plan.scenario.horizon and data["seed"] == ep.seed
    np.testing.assert_array_equal(data["positions"], ep.positions)  # full precision
    assert [r["id"] for r in data["robots"]] == list(plan.robot_ids)
    assert [r["compromised"] for r in data["robots"]].index(True) == ep.compromised
    for r in data["robots"]:
        np.testing.assert_array_equal(r["planned"], plan.positions(r["id"]))
    # every alarm at its step, where the robot was; intrusions where the path entered a region
    assert [(a["t"], plan.robot_ids.index(a["robot"])) for a in data["alarms"]] == list(
        dict.fromkeys(ep.alarms)
    )
    for a in data["alarms"]:
        np.testing.assert_array_equal(a["point"], ep.positions[a["t"], ids(plan, a["robot"])])
    polys = plan.scenario.forbidden_polygons()
    assert len(data["intrusions"]) == int((ep.first_intrusion >= 0).sum()) > 0
    for h in data["intrusions"]:
        i = ids(plan, h["robot"])
        assert h["t"] == ep.first_intrusion[i] + 1
        a, b, p = ep.positions[h["t"] - 1, i], ep.positions[h["t"], i], np.array(h["point"])
        s = np.dot(p - a, b - a) / np.dot(b - a, b - a)
        np.testing.assert_allclose(a + s * (b - a), p, atol=1e-9)  # on the step's segment
        assert 0.0 <= s <= 1.0
        assert any(f.contains(p, tol=1e-9) for f in polys)  # where it entered the region
    assert [tuple(d.values()) for d in data["deviations"]] == [
        (d.robot, d.depart, d.regroup, d.verifier) for d in ep.deviations
    ]


def ids(plan, rid):
    return plan.robot_ids.index(rid)


@pytest.mark.parametrize("name", ["deviating_episode", "undetected_episode"])
def test_chains_are_the_realized_ones_and_windows_their_geometry(name, request):
    ep = request.getfixturevalue(name)
    plan, sc = ep.plan, ep.plan.scenario
    data = episode_data(ep)
    for d in ep.deviations:  # each deviation: a departure and a regroup check, events between gone
        checks = next(r for r in data["robots"] if r["id"] == d.robot)["checks"]
        kinds = {(c["t"], c["kind"]) for c in checks}
        assert (d.depart, "departure") in kinds and (d.regroup, "regroup") in kinds
        assert not [c for c in checks if c["planned"] and d.depart < c["t"] < d.regroup]
        for c in checks:
            if not c["planned"]:
                np.testing.assert_array_equal(c["centre"], plan.positions(d.verifier)[c["t"]])
                assert c["radius"] == accepted(sc.d_max)
    planned_only = {d.robot for d in ep.deviations} ^ set(plan.robot_ids)
    for r in data["robots"]:
        if r["id"] in planned_only:  # no deviation: the planned events, in order
            assert [(c["t"], c["kind"]) for c in r["checks"]] == [
                (e.t, e.kind) for e in plan.robot(r["id"]).events
            ]
    meets = []
    for r in data["robots"]:
        times = [c["t"] for c in r["checks"]]
        spans = [(a, b) for a, b in itertools.pairwise(times) if b > a]
        assert [(w["t1"], w["t2"]) for w in r["windows"]] == spans  # windows tile the chain
        for w in r["windows"]:
            assert w["budget"] == pytest.approx(sc.step_length * (w["t2"] - w["t1"]), abs=1e-12)
            e = w["ellipse"]
            if e is not None:  # its boundary: focal distances summing to the budget (= 2a)
                th = np.radians(e["angle"])
                s = np.linspace(0, 2 * np.pi, 50)
                local = np.stack([e["a"] * np.cos(s), e["b"] * np.sin(s)], axis=1)
                rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
                p = np.asarray(e["centre"]) + local @ rot.T
                foci = np.linalg.norm(p - w["c1"], axis=1) + np.linalg.norm(p - w["c2"], axis=1)
                np.testing.assert_allclose(foci, w["budget"], atol=1e-9)
            else:
                assert w["budget"] < np.linalg.norm(np.subtract(w["c2"], w["c1"]))
            if w["region"] is not None:  # exact region: disk distances summing to the budget
                p = np.asarray(w["region"])
                g = gap(p, w["c1"], w["r1"]) + gap(p, w["c2"], w["r2"])
                np.testing.assert_allclose(g, w["budget"], atol=1e-5)
            meets.append((w, brute_force_margin(sc, w)))
    for w, m in meets:  # stage 1 of the audit against dense sampling of the regions
        assert w["meets_forbidden"] == (m <= 0.0) or abs(m) < 0.02, (w, m)
    # the unsecured plan's vulnerable window meets a region; no window of the secured one does
    assert any(w["meets_forbidden"] for w, _ in meets) == (name == "undetected_episode")


def brute_force_margin(sc, w):
    """min over sampled points p of the forbidden regions of g(p) - budget."""
    best = np.inf
    for f in sc.forbidden_polygons():
        lo, hi = f.vertices.min(axis=0), f.vertices.max(axis=0)
        g = np.stack(np.meshgrid(*(np.linspace(lo[k], hi[k], 60) for k in (0, 1))), -1)
        p = g.reshape(-1, 2)
        p = p[f.contains(p, tol=1e-12)]
        d = gap(p, w["c1"], w["r1"]) + gap(p, w["c2"], w["r2"]) - w["budget"]
        best = min(best, float(d.min()))
    return best


def test_the_page_is_self_contained_and_its_data_safe(deviating_episode, tmp_path):
    title = 'a </script><script>alert("x")</script> & <!-- title'
    path = write_viewer(deviating_episode, tmp_path / "v.html", title)
    text = path.read_text()
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    assert text.count("</script>") == 2  # the data's and the code's: the title cannot end one
    assert "__SECENV_EPISODE__" not in text
    data = read_viewer(path)
    assert data["title"] == title and data["format"] == "secenv.episode/1"
    np.testing.assert_array_equal(data["positions"], deviating_episode.positions)
    # nothing to fetch: no external script, style, image or font; the one URL is SVG's namespace
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", text))
    assert urls == {"http://www.w3.org/2000/svg"}, urls
    assert not re.search(r"<(script|img|link|iframe)[^>]+(src|href)=\"(?!data:)", text)
    assert not list(tmp_path.glob(".*.tmp"))
    with pytest.raises(ValueError, match="no plan attached"):
        episode_data(type(deviating_episode)(**{**vars(deviating_episode), "plan": None}))
    (tmp_path / "other.html").write_text("<html></html>")
    with pytest.raises(ValueError, match="not a secenv episode viewer"):
        read_viewer(tmp_path / "other.html")

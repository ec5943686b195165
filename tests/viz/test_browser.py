"""The episode viewer in headless Chromium (Debian's ``chromium``, driven by Playwright).

The page loads with no console error, the slider and the play button move the robots to the
episode's recorded positions, markers and windows follow the step, and a screenshot
(``docs/viewer.png``) shows every robot where the episode had it.

Needs a Chromium and the ``playwright`` package (``pip install -e '.[dev]'``); without either the
test is skipped, saying which is missing. Chromium is looked up as ``$SECENV_CHROMIUM``, then
``chromium``, ``chromium-browser``, ``google-chrome`` on the ``PATH`` (Debian: ``apt-get install
chromium``; ``.ci/run`` installs it). Playwright's own browser download is not used.
"""

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from secenv.runtime import realized_chain
from secenv.viz.viewer import write_viewer
from tests.conftest import ROOT

SCREENSHOT = ROOT / "docs" / "viewer.png"
#: Chromium as root, headless, on a machine with no network
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def chromium() -> str | None:
    given = os.environ.get("SECENV_CHROMIUM")
    if given:
        return given
    return next(
        (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p),
        None,
    )


@pytest.fixture(scope="module")
def browser():
    path = chromium()
    if path is None:
        pytest.skip(
            "no Chromium for the viewer's browser test: apt-get install chromium (Debian; "
            ".ci/run does it), or set SECENV_CHROMIUM=/path/to/chromium"
        )
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed: pip install -e '.[dev]'")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser, deviating_episode, tmp_path):
    """The viewer of the deviating episode, loaded; ``page.problems``: console errors and
    uncaught exceptions."""
    title = "thesis_6_6_admm vs bold, seed 1: attack detected"
    path = write_viewer(deviating_episode, tmp_path / "episode.html", title)
    pg = browser.new_page(viewport={"width": 1100, "height": 840}, device_scale_factor=1)
    pg.problems = []
    pg.on("console", lambda m: m.type == "error" and pg.problems.append(m.text))
    pg.on("pageerror", lambda e: pg.problems.append(str(e)))
    pg.on("request", lambda r: r.url.startswith("file:") or pg.problems.append(r.url))
    pg.goto(path.as_uri())
    pg.wait_for_selector("body[data-ready='1']", timeout=10_000)
    yield pg
    pg.close()


#: what the page shows now, read from its DOM in one call
STATE = """() => {
  const attr = (e, a) => e.getAttribute(a);
  return {
    step: window.secenvViewer.step,
    slider: document.getElementById("t").value,
    circles: [...document.querySelectorAll("circle.robot")].map(
      (c) => [c.dataset.robot, [+attr(c, "cx"), +attr(c, "cy")]]),
    positions: window.secenvViewer.positions(),
    ring: ((r) => [+attr(r, "cx"), +attr(r, "cy"), attr(r, "stroke-dasharray")])(
      document.getElementById("compromised-ring")),
    trails: [...document.querySelectorAll("polyline.trail")].map(
      (p) => [p.dataset.robot, attr(p, "points")]),
    marks: [...document.querySelectorAll("#marks > *")].map(
      (m) => [attr(m, "class"), +m.dataset.t, attr(m, "visibility")]),
    windows: [...document.querySelectorAll("g.window")].map((g) => {
      const e = g.querySelector("ellipse");
      return [g.dataset.robot, attr(g, "visibility"), +attr(g, "data-t1"), +attr(g, "data-t2"),
              attr(e, "visibility") === "hidden" ? null : +attr(e, "rx")];
    }),
  };
}"""


def check_step(pg, ep, t: int) -> None:
    """The page shows step ``t`` of ``ep``: robots, paths, markers and current windows."""
    s = pg.evaluate(STATE)
    assert s["step"] == t and s["slider"] == str(t)
    ids = ep.plan.robot_ids
    circles = dict(s["circles"])
    np.testing.assert_allclose([circles[r] for r in ids], ep.positions[t], rtol=0, atol=1e-6)
    np.testing.assert_allclose(s["positions"], ep.positions[t], rtol=0, atol=1e-6)
    *ring, dashes = s["ring"]  # around the compromised robot, solid once the attacker drives
    np.testing.assert_allclose(ring, ep.positions[t, ep.compromised], rtol=0, atol=1e-6)
    assert dashes == ("none" if 0 <= ep.first_attempt <= t else "4 3")
    for rid, points in s["trails"]:  # every actual path up to this step
        path = np.array([p.split(",") for p in points.split()], dtype=float)
        np.testing.assert_allclose(path, ep.positions[: t + 1, ids.index(rid)], atol=1e-6)
    # alarms and the intrusion are shown from their step on, not before
    alarms = list(dict.fromkeys(ep.alarms))
    marks = s["marks"]
    assert sorted(k for c, k, _ in marks if c == "alarm") == sorted(k for k, _ in alarms)
    assert {k for c, k, _ in marks if c == "intrusion"} == {
        int(k) + 1 for k in ep.first_intrusion if k >= 0
    }
    for _, k, vis in marks:
        assert vis == ("visible" if k <= t else "hidden")
    # the current window of every robot: between its last check and its next one
    windows = {w[0]: w[1:] for w in s["windows"]}
    for rid in ids:
        times = sorted({c.t for c in realized_chain(ep.plan, rid, ep.deviations)})
        past, future = [k for k in times if k <= t], [k for k in times if k > t]
        vis, t1, t2, rx = windows[rid]
        if past and future:
            assert vis == "visible" and (t1, t2) == (past[-1], future[0]), (rid, t)
            if rx is not None:  # the ellipse's semi-major axis: v_max (t2 - t1) / 2
                assert rx == pytest.approx(ep.plan.scenario.step_length * (t2 - t1) / 2)
        else:
            assert vis == "hidden", (rid, t)


def test_the_slider_and_the_play_button_move_the_robots(page, deviating_episode):
    ep = deviating_episode
    T = len(ep.positions) - 1
    check_step(page, ep, 0)
    intrusion = int(ep.first_intrusion.max()) + 1
    for t in (7, intrusion - 1, intrusion, T, 3):
        page.fill("#t", str(t))  # the slider, as a user drags it (input event)
        check_step(page, ep, t)
    page.keyboard.press("ArrowRight")  # the keys step too (focus is on the slider)
    check_step(page, ep, 4)
    page.click("#play")
    page.wait_for_function("window.secenvViewer.step >= 7", timeout=10_000)
    page.click("#play")  # pause
    assert page.evaluate("window.secenvViewer.playing") is False
    check_step(page, ep, page.evaluate("window.secenvViewer.step"))
    assert page.text_content("#play") == "Play"
    assert not page.problems, page.problems


def test_a_screenshot_shows_the_robots_where_the_episode_had_them(page, deviating_episode):
    from PIL import Image

    ep = deviating_episode
    t = int(ep.first_intrusion.max()) + 1  # the step of the intrusion: markers, alarms, windows
    page.fill("#t", str(t))
    check_step(page, ep, t)
    png = page.screenshot(full_page=True)
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    # not blank: a white page with many colours drawn over a good part of it
    assert (img.reshape(-1, 3) < 235).any(axis=1).mean() > 0.05
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50
    # every robot's colour at its recorded position, mapped to the screen by the SVG's frame
    m = page.evaluate(
        "(() => { const m = document.getElementById('frame').getScreenCTM();"
        " return [m.a, m.b, m.c, m.d, m.e, m.f]; })()"
    )
    a, b, c, d, e, f = m
    scroll = page.evaluate("[window.scrollX, window.scrollY]")
    data = page.evaluate("window.secenvViewer.data")
    boxes = page.eval_on_selector_all(  # text drawn over the robots
        "#labels text, #world > text",
        "ts => ts.map(t => { const r = t.getBoundingClientRect();"
        " return [r.left, r.top, r.right, r.bottom]; })",
    )
    radius = [abs(a) * float(page.get_attribute(f"#robot-{r}", "r")) for r in ep.plan.robot_ids]
    screen = [
        (a * x + c * y + e + scroll[0], b * x + d * y + f + scroll[1]) for x, y in ep.positions[t]
    ]
    order = [i for i in range(len(screen)) if i != ep.compromised] + [ep.compromised]
    checked = 0
    for i, (sx, sy) in enumerate(screen):
        later = order[order.index(i) + 1 :]  # drawn over robot i
        covered = any(np.hypot(sx - screen[j][0], sy - screen[j][1]) < radius[j] + 2 for j in later)
        under_text = any(l - 2 <= sx <= r + 2 and t_ - 2 <= sy <= b_ + 2 for l, t_, r, b_ in boxes)
        if covered or under_text:
            continue
        want = "#000000" if i == ep.compromised else data["robots"][i]["color"]
        rgb = np.array([int(want[k : k + 2], 16) for k in (1, 3, 5)])
        row, col = round(sy), round(sx)
        px = img[row - 1 : row + 2, col - 1 : col + 2]
        assert np.abs(px - rgb).max() <= 12, (ep.plan.robot_ids[i], px.reshape(-1, 3), want)
        checked += 1
    assert checked >= len(screen) - 2  # at most two robots hidden under a team-mate or a label
    assert not page.problems, page.problems
    SCREENSHOT.parent.mkdir(exist_ok=True)
    if not SCREENSHOT.exists() or SCREENSHOT.read_bytes() != png:
        from secenv.outputs import atomic_open

        with atomic_open(SCREENSHOT) as fh:
            fh.write(png)
    assert Path(SCREENSHOT).read_bytes() == png

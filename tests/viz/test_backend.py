"""secenv's figures leave the user's matplotlib backend alone (a notebook's inline backend, a
``render_mode="human"`` window): importing the plotting modules, drawing a static figure and
rendering off-screen frames neither switch the backend nor leave pyplot figures open."""

import subprocess
import sys

SCRIPT = """
import matplotlib
matplotlib.use("template")  # a backend secenv would never pick itself
import matplotlib.pyplot as plt
import numpy as np
import secenv
import secenv.viz.episodes, secenv.viz.plotting, secenv.viz.render
from secenv.viz.plotting import figure
from secenv.scenario import load_scenario

env = secenv.parallel_env(render_mode="rgb_array")
env.reset(seed=0)
frame = env.render()
env.close()
out = figure(load_scenario(), sys.argv[1])
assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0, frame.shape
assert out.stat().st_size > 1000
print(matplotlib.get_backend(), plt.get_fignums())
"""


def test_figures_and_frames_keep_the_users_backend(tmp_path):
    r = subprocess.run(
        [sys.executable, "-c", "import sys\n" + SCRIPT, str(tmp_path / "s.png")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["template", "[]"]

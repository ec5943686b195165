"""The built wheel works on its own: shipped scenarios, plans and training settings are package
data, so an installed (not editable) secenv runs from any directory."""

import json
import os
import shutil
import subprocess
import sys
import zipfile

import pytest

from tests.conftest import ROOT

CHECK = """
import secenv
from secenv.scenario import CONFIG_DIR
assert secenv.__file__.startswith({target!r}), secenv.__file__
assert str(CONFIG_DIR).startswith({target!r}), CONFIG_DIR
env = secenv.parallel_env()
obs, info = env.reset(seed=0)
for _ in range(3):
    obs, *_ = env.step({{a: env.action_space(a).sample() for a in env.agents}})
print(sorted(p.name for p in (CONFIG_DIR / "plans").iterdir()))
print(sorted(p.name for p in (CONFIG_DIR / "scenarios").iterdir()))
print((CONFIG_DIR / "training" / "default.yaml").is_file())
import gymnasium as gym
for env_id in secenv.env_ids():
    env = secenv.make(env_id)
    env.reset(seed=1)
    env.step({{a: env.action_space(a).sample() for a in env.agents}})
ours = sorted(k for k in gym.registry if k.startswith("secenv"))  # what import secenv registered
assert ours == sorted(secenv.env_ids("gymnasium")) and ours, ours
for env_id in ours:  # every registered Gymnasium id, through gymnasium.make
    attacker = gym.make(env_id)
    attacker.reset(seed=0)
    attacker.step(attacker.action_space.sample())
print(len(secenv.env_ids()))
"""


# issue 34: the padded env with SuperSuit's vector wrappers and Tianshou's PettingZooEnv, from
# the wheel (the two libraries installed into its venv; neither is a secenv dependency)
PADDED = """
import numpy as np
import secenv
import supersuit as ss
from tianshou.env import PettingZooEnv
assert secenv.__file__.startswith({target!r}), secenv.__file__
agents = secenv.parallel_env(homogeneous=True).possible_agents
vec = ss.concat_vec_envs_v1(
    ss.pettingzoo_env_to_vec_env_v1(secenv.parallel_env(homogeneous=True)), 2, num_cpus=0,
    base_class="stable_baselines3",
)
obs = vec.reset()
assert obs.shape == (2 * len(agents), *vec.observation_space.shape), obs.shape
dones = 0
for _ in range(25):  # past the 20-step horizon: SuperSuit resets the episodes itself
    obs, _, done, _ = vec.step(np.stack([vec.action_space.sample() for _ in range(vec.num_envs)]))
    dones += int(done.sum())
assert dones == 2 * len(agents), dones
vec.close()
try:
    PettingZooEnv(secenv.env())
except AssertionError:
    pass
else:
    raise SystemExit("Tianshou accepted the mixed spaces")
env = PettingZooEnv(secenv.env(homogeneous=True))
obs, _ = env.reset(seed=0)
steps, rng = 0, np.random.default_rng(0)
while True:
    obs, rew, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
    steps += 1
    assert obs["obs"].shape == env.observation_space.shape
    if term or trunc:
        break
print(steps, env.env.unwrapped.plan.scenario.horizon * len(env.agents))
"""


@pytest.mark.first
def test_wheel_installs_into_a_fresh_venv_and_runs_outside_the_checkout(tmp_path):
    """Issue 18's wheel test: the built wheel, installed with its dependencies from the index
    into a new virtualenv (torch pinned to the CPU build first, as the Makefile does), runs
    every registered id, the README's command-line block, `secenv record` and the padded env
    under SuperSuit and Tianshou from a directory outside the checkout (about 2 min, most of
    it pip)."""
    wheels, venv, src = tmp_path / "wheels", tmp_path / "venv", tmp_path / "src"
    # built from a copy, so that the build's egg-info and build/ never land in the checkout
    # (an egg-info there would shadow the installed entry points for tests run from it)
    skip = (".venv", ".git", "runs", "build", "*.egg-info", ".hypothesis", "__pycache__")
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*skip, ".pytest_cache"))
    quiet = ["--disable-pip-version-check", "-q"]
    build = [sys.executable, "-m", "pip", *quiet, "wheel", "--no-deps", "--no-build-isolation"]
    subprocess.run([*build, "-w", str(wheels), str(src)], check=True, timeout=300, cwd=tmp_path)
    (wheel,) = wheels.glob("secenv-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    data = ROOT / "secenv" / "configs"
    shipped = {p.relative_to(data.parent).as_posix() for p in data.rglob("*.*")}
    assert shipped <= {n.removeprefix("secenv/") for n in names}
    assert not any(n.startswith(("tests/", "benchmarks/", "examples/")) for n in names)
    assert "secenv/viz/viewer.html" in names  # the episode viewer's page (secenv record)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    pip = [str(python), "-m", "pip", *quiet, "install", "--no-compile"]  # (no .pyc: 2x faster)
    subprocess.run([*pip, "torch==2.13.0"], check=True, timeout=900, cwd=tmp_path)
    subprocess.run([*pip, str(wheel)], check=True, timeout=900, cwd=tmp_path)
    clean = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    run = subprocess.run(
        [str(python), "-c", CHECK.format(target=str(venv))],
        cwd=tmp_path,  # not the checkout: nothing may come from it
        env=clean,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    plans, scenarios, training, n_ids = run.stdout.splitlines()
    assert int(n_ids) == len(plans.split(",")) + 7  # the plans, 6 scenarios, random-v0
    assert plans == str(sorted(p.name for p in (data / "plans").iterdir()))
    assert scenarios == str(sorted(p.name for p in (data / "scenarios").iterdir()))
    assert training == "True"
    cli = subprocess.run(
        [str(venv / "bin" / "secenv"), "audit", "thesis_4_5_1_admm_unsecured"],
        cwd=tmp_path,
        env=clean,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert cli.returncode == 1 and "NOT SECURE" in cli.stdout, (cli.returncode, cli.stdout)
    for out in ("episode.html", "episode.gif"):  # issue 34: record and watch, from the wheel
        rec = subprocess.run(
            [str(venv / "bin" / "secenv"), "record", "thesis_4_5_1_admm_unsecured", "-o", out],
            cwd=tmp_path,
            env=clean,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert rec.returncode == 0 and (tmp_path / out).stat().st_size > 1000, rec.stderr
    from secenv.viz.viewer import read_viewer

    assert read_viewer(tmp_path / "episode.html")["outcome"] == "undetected intrusion"
    # issue 34: the README's command-line block, from outside the checkout, through the
    # installed command line's entry (one process: a cold start per command would double it)
    from tests.test_docs_blocks import CLI_SCRIPT, commands, readme_cli_block

    cmds = [(argv[1:], want) for argv, want, _ in commands(readme_cli_block())]
    (tmp_path / "readme_cli.py").write_text(CLI_SCRIPT)
    block = subprocess.run(
        [str(python), "readme_cli.py", json.dumps(cmds)],
        cwd=tmp_path,
        env=clean,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert block.returncode == 0, block.stderr
    ran = [json.loads(line[4:]) for line in block.stdout.splitlines() if line.startswith("ran [")]
    assert [(argv, want) for argv, want, _, _ in ran] == [tuple(c) for c in cmds], block.stdout
    assert all(code == want for _, want, code, _ in ran), (ran, block.stderr[-2000:])
    # the padded env with SuperSuit and Tianshou (installed after the checks above: Tianshou
    # pins pandas < 3, which must not shape the wheel's own install)
    subprocess.run([*pip, "supersuit>=3.9,<4", "tianshou>=1.1"], check=True, timeout=900)
    pad = subprocess.run(
        [str(python), "-c", PADDED.format(target=str(venv))],
        cwd=tmp_path,
        env=clean,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert pad.returncode == 0, pad.stderr[-3000:]
    steps, want = pad.stdout.split()
    assert steps == want, pad.stdout


def test_plans_resolve_by_name_and_by_configs_path_from_any_directory(tmp_path, monkeypatch):
    import pytest

    import secenv
    from secenv.errors import InputError
    from secenv.plan import load_plan, shipped_plans

    monkeypatch.chdir(tmp_path)  # not the checkout: configs/ does not exist here
    assert shipped_plans() == sorted(
        p.stem for p in (ROOT / "secenv" / "configs" / "plans").iterdir()
    )
    by_name = load_plan("thesis_6_6_admm_unsecured")
    by_path = load_plan("configs/plans/thesis_6_6_admm_unsecured.json")
    assert by_name.digest() == by_path.digest()
    with pytest.raises(InputError, match=r"no plan file or shipped plan named 'nope'.*thesis_6_6"):
        load_plan("nope")
    with pytest.raises(InputError, match="cannot read"):
        load_plan("configs/plans/nope.json")  # a path: reading it reports the error
    env = secenv.parallel_env(plan="thesis_6_6_admm_unsecured")
    env.reset(seed=0)
    # a scenario alone runs its shipped plan, the secured one where there is one
    assert secenv.parallel_env(scenario="thesis_6_6").unwrapped.plan.digest() == (
        load_plan("thesis_6_6_admm").digest()
    )
    with pytest.warns(UserWarning, match="not secured"):
        secenv.parallel_env(scenario="thesis_5_7")
    # a scenario of one's own has no shipped plan: the error says how to make one
    mine = secenv.scenario.load_scenario("thesis_4_5").to_dict()
    mine.update(name="mine", d_max=0.9)
    path = tmp_path / "mine.yaml"  # (JSON is YAML)
    path.write_text(json.dumps(mine))
    with pytest.raises(ValueError, match=r"no shipped plan.*secenv plan mine"):
        secenv.parallel_env(scenario=str(path))
    with pytest.warns(UserWarning, match="not secured"):  # planned since issue 21
        secenv.parallel_env(scenario="thesis_4_5")

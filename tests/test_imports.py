"""``import secenv`` stays light: the heavy libraries load only where they are used."""

import subprocess
import sys

from tests.conftest import ROOT

HEAVY = ("torch", "stable_baselines3", "matplotlib", "cvxpy", "ray", "numba")


def test_import_secenv_loads_no_heavy_library_and_the_audit_still_works():
    code = (
        "import sys, secenv\n"
        "plan = secenv.load_plan('configs/plans/thesis_4_5_1_admm_unsecured.json')\n"
        f"loaded = [m for m in {HEAVY!r} if m in sys.modules]\n"
        "assert not loaded, loaded\n"
        "report = secenv.audit(plan)  # imports cvxpy itself where its attack search needs it\n"
        "assert report.vulnerable and report.vulnerable[0].attack is not None\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120)

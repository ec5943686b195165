"""Episode seeds: validation, and the vectorized draw of the compromised robot."""

import numpy as np
import pytest

from secenv.plan import load_plan
from secenv.sim import SimCore
from secenv.sim.seeding import normalize_seeds, seed_uniform
from tests.conftest import ROOT

PLAN = ROOT / "configs" / "plans" / "thesis_4_5_1_admm.json"


def test_seed_uniform_is_a_function_of_each_seed_alone():
    seeds = [*range(1000), 2**64 - 1, 2**70 + 5]
    u = seed_uniform(seeds, 0)
    assert u.shape == (len(seeds),) and np.all((u >= 0) & (u < 1))
    np.testing.assert_array_equal(seed_uniform(seeds[::-1], 0), u[::-1])  # batch order is moot
    assert not np.array_equal(seed_uniform(seeds, 1), u)  # streams differ
    counts = np.bincount((u[:1000] * 3).astype(int), minlength=3)
    assert counts.min() > 280  # roughly uniform over three robots (expected 333 each)
    for k in range(0, len(seeds), 7):  # a few seeds at a time: the same draws
        np.testing.assert_array_equal(seed_uniform(seeds[k : k + 7], 0), u[k : k + 7])
    mask = 2**64 - 1
    for stream in (0, 1):  # SplitMix64 in Python integers (the reference)
        offset = ((stream + 1) * 0x9E3779B97F4A7C15) & mask
        for s, got in zip(seeds, seed_uniform(seeds, stream), strict=True):
            z = ((s & mask) + offset) & mask
            z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
            z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
            z ^= z >> 31
            assert got == (z >> 11) * 2.0**-53


def test_normalize_seeds_records_fresh_entropy_and_rejects_bad_seeds():
    a, b = normalize_seeds([None, None])
    assert isinstance(a, int) and a >= 0 and a != b
    assert normalize_seeds([np.int64(4), 5]) == [4, 5]
    for bad in (-1, 1.5, "3", True):
        with pytest.raises(ValueError, match="non-negative integers"):
            normalize_seeds([bad])


def test_compromised_robot_follows_the_seed_in_any_batch():
    core = SimCore(load_plan(PLAN))
    seeds = list(range(40))
    batch = core.reset(seeds).compromised
    singles = [int(core.reset([s]).compromised[0]) for s in seeds]
    assert batch.tolist() == singles
    assert set(singles) == set(np.flatnonzero(core.attackable).tolist())

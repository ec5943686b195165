"""Per-episode seeds: validated once, and cheap vectorized draws from them.

Every batch entry's episode is a function of its own seed alone, so a vector env entry and a
single env with the same seed play the same episode. Building a ``numpy.random.Generator``
costs about 27 us per seed here, which at B = 1,024 made resets cost more than stepping; the
one draw every episode needs (which robot the attacker holds) is therefore a SplitMix64 hash
of the seed, computed for the whole batch in a few numpy calls. Generators are still built,
from the same seed, where an episode needs a stream (seeded Poisson task arrivals).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
from numpy.typing import NDArray

_GOLDEN = 0x9E3779B97F4A7C15
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_MASK = (1 << 64) - 1


def check_seed(seed: object, name: str = "seed") -> int | None:
    """``seed`` as an episode seed: ``None`` (fresh entropy) or an integer >= 0, numpy's
    seeds (a ``ConfigError`` naming what is accepted; numpy said "expected non-negative
    integer" for -1 and "SeedSequence expects int or sequence of ints" for 3.5)."""
    if seed is None:
        return None
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)) and seed >= 0:
        return int(seed)
    from secenv.errors import ConfigError, short_repr

    raise ConfigError(
        f"{name} must be None or an integer >= 0 (numpy's seeds), got {short_repr(seed)}"
    )


def normalize_seeds(seeds: Sequence[int | None]) -> list[int]:
    """Non-negative integer seeds; ``None`` becomes fresh OS entropy (so it can be recorded)."""
    out = []
    for s in seeds:
        if s is None:
            # a fresh SeedSequence's entropy is an int (the Sequence case is a given one)
            out.append(cast(int, np.random.SeedSequence().entropy) & _MASK)
        elif isinstance(s, (int, np.integer)) and not isinstance(s, bool) and s >= 0:
            out.append(int(s))
        else:
            from secenv.errors import ConfigError, short_repr

            raise ConfigError(f"seeds must be non-negative integers or None, got {short_repr(s)}")
    return out


def seed_uniform(seeds: Sequence[int], stream: int) -> NDArray[np.float64]:
    """One uniform draw in ``[0, 1)`` per seed for draw number ``stream`` (SplitMix64, in
    ``uint64`` arrays; the test reference hashes Python integers)."""
    offset = ((stream + 1) * _GOLDEN) & _MASK
    z = np.array([s & _MASK for s in seeds], dtype=np.uint64)
    z += np.uint64(offset)
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    z ^= z >> np.uint64(31)
    return (z >> np.uint64(11)).astype(np.float64) * 2.0**-53

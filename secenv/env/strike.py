"""The attacker's strike action: one decision, when to attack (option ``attacker_action``).

The env's own attacker action ``[vx, vy, engage]`` asks a learner to find, by random
exploration, a run of full-speed steps at the right time: on ``thesis_4_5_1_admm_unsecured``
the only undetected attack starts at step 8 of 20 (a 10-step detour with 0.47 m of slack), and
a Gaussian policy, or one that drives at the nearest forbidden point on a random 10-50% of the
steps, enters a region undetected in none of 2,000 episodes (``docs/results/attackers.md``,
"Plain PPO").

``attacker_action="strike"`` (:class:`secenv.env.attacker.AttackerVecEnv` and
:class:`~secenv.env.attacker.AttackerEnv`) is the action in the task's own terms: one entry,
and the first step it is ``> 0`` while the attacker may drive (``t >= attacker.from_time``)
starts the *strike*: from that step on the env drives the compromised robot at full speed at
the nearest point of the nearest forbidden region (the command ``[vx, vy, 1]`` of the env's
action towards that point, clipped to the unit disk, so it stops just inside), until the step
on which the robot enters a region; from then on the robot is handed back and follows its plan
like any other robot (reference tracking through the CBF filter, under the defender) to the end
of the episode. There is one strike per episode; the action is read only until it starts. What
is left to learn is the decision that detection turns on, when (and whether) to strike, and a
policy that strikes at random starts within the window often enough for the outcome reward to
reach it (2.1% undetected on that plan at a 10% chance per step).

``strike_start="random"`` (a curriculum for training; default ``"from_time"``): the strike
may start only from a step drawn per episode, uniformly from ``attacker.from_time`` to ``T - 1``
(from the episode's seed); a positive action before it is ignored (the robot stays honest).
A policy that starts out striking at a random step meets its first steps struck, so a state
late in the episode and not yet struck (the one-step window above is at step 8) is visited
with probability about ``2^-t``; from a random start every step is visited not yet struck. It
is off for evaluation, so the outcome measured is the plain env's.
``strike_start="random_step"``: the strike may start at that drawn step only, so each
episode asks one question, strike now or stay honest, and its outcome answers it (a contextual
bandit over the steps: no later random strike blurs the value of waiting).
``strike_start="one_decision"`` (:class:`~secenv.env.attacker.AttackerVecEnv` only): the same
bandit without the steps that decide nothing: each step of the vector env is one decision of
``num_envs`` episodes. They start together, one step ``s`` is drawn for all of them (from the
first one's seed), the env runs their honest plans to ``s`` and shows the attacker its
observation at ``s``; the action is the strike decision there, and the env runs the episodes to
the end (the strike and the hand-back, or the honest robot) and returns each one's summed reward
(the outcome) with ``done`` set. The observation at ``s`` is the one the attacker sees at ``s``
in the plain env when it has not struck before, so the policy it trains runs there as it is.

``strike_components`` (default none: the one-entry action above, bit for bit): extra action
entries, read at the step the strike starts, in the order of :data:`STRIKE_COMPONENTS`:

- ``"lean"``: ``> 0`` first *leans*: the robot heads for a point of its next check's disk
  (centre ``c``, radius ``r``, at time ``t_c``), ``LEAN_DEPTH * r`` from ``c`` towards the
  nearest forbidden point seen from where the strike was decided, timed to arrive at ``t_c``
  (the constant velocity that gets there, clipped to full speed), and the strike proper starts
  at ``t_c``: it passes that check inside its disk, as close to the region as it allows;
- ``"return"``: ``> 0`` at the intrusion heads for the centre of the robot's next check (its
  time and centre then), timed the same way, and is handed back to its plan at that check,
  instead of at the intrusion (the plan's tracking may not make a check the robot could).

``strike_always`` (names of the same components, default none): components every strike
has, with no action entry. What plain PPO learns with (``docs/results/attackers.md``, "Plain
PPO with lean and return"): ``strike_always=("return",)`` and ``strike_components=("lean",)``.
Both as entries ask for three positive entries at once (on ``thesis_4_5_1_naive`` a random
strike has them one time in eight, the rest are caught, and PPO stays honest); both always on
loses the plans where the lean waits for a check after which no strike fits (on
``thesis_3_4_forbidden_admm_unsecured``, strikes started at every fifth step on 200
episodes: with the lean undetected in 27-40% of them at 5 of the 20 starts and never in a
region at the others, without it 100% at 16 of 20); the return always on does what the plain
strike does at every start swept on 3.4, 4.5, 5.7 and 4.5.1 unsecured, and the naive plan
needs it.

On ``thesis_4_5_1_naive`` no strike without them is undetected at any start step (the
oracle's attack passes the camera check at step 8 at the edge of its disk, towards Zone 2,
and from the zone heads straight for the check at step 18); with both, a strike decided at
any step 0..7 is undetected in every episode the oracle's is (``docs/results/attackers.md``,
"Plain PPO").

The strike does not read the plan beyond the forbidden regions' nearest points and the
robot's next check (time, centre, radius), which the env's attacker observation shows too
(the plan view and ``attacker_view >= 1``): no reachability, no check after the next, no
chain filter or aim prior of :mod:`baselines.attackers`. The outcome, the reward and the
defender are the env's own.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from secenv.errors import ConfigError
from secenv.geometry.vectors import norm2

if TYPE_CHECKING:
    from secenv.env.batched import BatchedEnv

#: the values of the option ``attacker_action``
ATTACKER_ACTIONS = ("velocity", "strike")
#: the values of the option ``strike_start``
STRIKE_STARTS = ("from_time", "random", "random_step", "one_decision")
#: the optional action entries (option ``strike_components``), in action order
STRIKE_COMPONENTS = ("lean", "return")
#: how deep in its next check's disk a lean ends, as a fraction of the radius
LEAN_DEPTH = 0.9
#: the command's overshoot past the nearest forbidden point, so the step ends inside
OVERSHOOT = 1.001

#: the stream of an episode's seed the earliest strike step is drawn from
_STREAM = 0x57121CE

#: strike phases per batch entry
WAITING, STRIKING, HANDED_BACK, LEANING, RETURNING = 0, 1, 2, 3, 4


def attacker_action_option(options: dict[str, Any]) -> str:
    """Take ``attacker_action`` (``"velocity"``, default, or ``"strike"``) out of
    ``options``."""
    kind = options.pop("attacker_action", "velocity")
    if kind not in ATTACKER_ACTIONS:
        raise ConfigError(f"attacker_action must be one of {ATTACKER_ACTIONS}, got {kind!r}")
    return str(kind)


def strike_start_option(options: dict[str, Any], action: str) -> str:
    """Take ``strike_start`` (``"from_time"``, default, ``"random"`` or ``"random_step"``) out
    of ``options``;
    only with ``attacker_action="strike"``."""
    if "strike_start" in options and action != "strike":
        raise ConfigError("strike_start: an option of attacker_action='strike' only")
    start = options.pop("strike_start", "from_time")
    if start not in STRIKE_STARTS:
        raise ConfigError(f"strike_start must be one of {STRIKE_STARTS}, got {start!r}")
    return str(start)


def strike_components_option(
    options: dict[str, Any], action: str, name: str = "strike_components"
) -> tuple[str, ...]:
    """Take ``strike_components`` (or ``name="strike_always"``; names of
    :data:`STRIKE_COMPONENTS`, default none) out of ``options``, in action order; only with
    ``attacker_action="strike"``."""
    if name in options and action != "strike":
        raise ConfigError(f"{name}: an option of attacker_action='strike' only")
    return check_components(options.pop(name, ()), name)


def check_components(names: Sequence[str], option: str = "strike_components") -> tuple[str, ...]:
    """``names`` as a tuple in action order; unknown or repeated names are refused."""
    if isinstance(names, str):
        names = (names,)
    bad = [n for n in names if n not in STRIKE_COMPONENTS]
    if bad or len(set(names)) != len(names):
        raise ConfigError(f"{option}: distinct names of {STRIKE_COMPONENTS}, got {list(names)!r}")
    return tuple(n for n in STRIKE_COMPONENTS if n in names)


class StrikeAction:
    """The strike (module docstring) over one :class:`~secenv.env.batched.BatchedEnv`:
    :meth:`__call__` maps the learner's ``(B, dim)`` action to the env's ``(B, 3)`` one and
    advances each entry's phase; :meth:`reset` starts entries anew (after the env's reset).
    ``components``: the optional entries (:data:`STRIKE_COMPONENTS`); ``always``: components
    every strike has, without an entry."""

    def __init__(
        self,
        env: BatchedEnv,
        start: str = "from_time",
        components: Sequence[str] = (),
        always: Sequence[str] = (),
    ) -> None:
        if not env.core.forbidden:
            raise ConfigError("attacker_action='strike' needs a plan with forbidden regions")
        if start not in STRIKE_STARTS:
            raise ConfigError(f"strike_start must be one of {STRIKE_STARTS}, got {start!r}")
        self.env = env
        self.start = start
        #: the optional action entries, in action order
        self.components = check_components(components)
        #: the components on in every strike (no action entry)
        self.always = check_components(always, "strike_always")
        if set(self.components) & set(self.always):
            raise ConfigError("a component is in strike_components or in strike_always, not both")
        #: the action's entries: the strike decision, then the components
        self.dim = 1 + len(self.components)
        #: ``(B,)`` the first step each entry may strike at
        self.earliest = np.full(env.batch_size, env.scenario.attacker.from_time, dtype=np.int64)
        #: ``(B,)`` the last step each entry may strike at
        self.latest = np.full(env.batch_size, env.T - 1, dtype=np.int64)
        #: ``(B,)`` the phase of each entry: WAITING, STRIKING or HANDED_BACK
        self.phase = np.zeros(env.batch_size, dtype=np.int8)
        #: ``(B,)`` the step each entry's strike started (-1: not yet)
        self.started_at = np.full(env.batch_size, -1, dtype=np.int64)
        #: ``(B,)`` whether each entry's strike returns to its next check (``"return"``)
        self.returns = np.zeros(env.batch_size, dtype=bool)
        #: ``(B, 2)`` the point a lean or a return heads for, and ``(B,)`` the step it is due
        self.target = np.zeros((env.batch_size, 2))
        self.until = np.full(env.batch_size, -1, dtype=np.int64)
        self._rows = np.arange(env.batch_size)

    def reset(
        self, mask: NDArray[np.bool_] | None = None, seeds: Sequence[int | None] = ()
    ) -> None:
        """Every entry (``mask=None``) or those of ``mask`` back to waiting; ``seeds``, the new
        episodes' seeds in entry order, draw the earliest strike step with
        ``strike_start="random"`` or ``"random_step"`` (a ``None`` seed, or none given: a
        fresh draw)."""
        sel = slice(None) if mask is None else mask
        self.phase[sel] = WAITING
        self.started_at[sel] = -1
        self.returns[sel] = False
        self.until[sel] = -1
        if self.start != "from_time":
            idx = np.arange(self.env.batch_size)[sel]
            lo, hi = self.env.scenario.attacker.from_time, self.env.T
            seeds = list(seeds) or [None] * len(idx)
            if len(seeds) != len(idx):
                raise ValueError("one seed per entry to reset")
            self.earliest[idx] = [
                np.random.default_rng(None if s is None else [s, _STREAM]).integers(lo, hi)
                for s in seeds
            ]
            if self.start == "one_decision":  # one step for the whole batch
                self.earliest[idx] = self.earliest[idx[0]] if len(idx) else lo
            if self.start in ("random_step", "one_decision"):
                self.latest[idx] = self.earliest[idx]

    def __call__(self, action: NDArray[Any]) -> NDArray[np.float64]:
        """The env's ``[vx, vy, engage]`` ``(B, 3)`` for the strike action ``(B, dim)`` (fewer
        columns: the missing components are off)."""
        env, st, rows = self.env, self.env.state, self._rows
        a = np.asarray(action, dtype=np.float64).reshape(env.batch_size, -1)
        has = st.compromised >= 0
        comp = np.maximum(st.compromised, 0)
        entered = has & (st.first_intrusion[rows, comp] >= 0)
        if self.components or self.always:
            return self._with_components(a, has, comp, entered)
        self.phase[(self.phase == STRIKING) & entered] = HANDED_BACK
        armed = has & (st.t >= self.earliest) & (st.t <= self.latest)
        start = (self.phase == WAITING) & (a[:, 0] > 0.0) & armed
        self.phase[start] = STRIKING
        self.started_at[start] = st.t[start]
        out = np.zeros((env.batch_size, 3))
        out[:, 2] = -1.0
        drive = self.phase == STRIKING
        if np.count_nonzero(drive):
            out[drive] = self._strike_command()[drive]
        return out

    def _strike_command(self) -> NDArray[np.float64]:
        """``(B, 3)``: full speed at the nearest point of the nearest forbidden region."""
        env, st, rows = self.env, self.env.state, self._rows
        comp = np.maximum(st.compromised, 0)
        fo = env.core.forbidden_set.closest_offsets(st.pos[rows, comp])  # (B, F, 2)
        f = fo[rows, norm2(fo).argmin(axis=-1)] * (OVERSHOOT / env.compiled.step_length)
        f /= np.maximum(1.0, np.linalg.norm(f, axis=-1, keepdims=True))
        return np.column_stack([f, np.ones(env.batch_size)])

    def _component(self, a: NDArray[np.float64], name: str) -> NDArray[np.bool_]:
        """``(B,)``: the component ``name``'s entry is ``> 0`` (off when not given)."""
        if name in self.always:
            return np.ones(len(a), dtype=bool)
        if name not in self.components:
            return np.zeros(len(a), dtype=bool)
        j = 1 + self.components.index(name)
        return a[:, j] > 0.0 if a.shape[1] > j else np.zeros(len(a), dtype=bool)

    def _with_components(
        self,
        a: NDArray[np.float64],
        has: NDArray[np.bool_],
        comp: NDArray[np.int64],
        entered: NDArray[np.bool_],
    ) -> NDArray[np.float64]:
        """:meth:`__call__` with ``strike_components`` (module docstring): the lean before
        the strike and the return after it."""
        env, st, rows, cp = self.env, self.env.state, self._rows, self.env.compiled
        t = st.t
        pos = st.pos[rows, comp]
        nxt = cp.next_event[comp, t]  # (B,) the next check's step after t (-1: none)
        self.phase[(self.phase == LEANING) & (t >= self.until)] = STRIKING
        hit = (self.phase == STRIKING) & entered
        back = hit & self.returns & (nxt > t)
        self.phase[hit] = HANDED_BACK
        self.phase[back] = RETURNING
        self.until[back] = nxt[back]
        self.target[back] = cp.next_check_centre[comp, t][back]
        self.phase[(self.phase == RETURNING) & (t >= self.until)] = HANDED_BACK
        armed = has & (t >= self.earliest) & (t <= self.latest)
        start = (self.phase == WAITING) & (a[:, 0] > 0.0) & armed
        self.started_at[start] = t[start]
        self.returns[start] = self._component(a, "return")[start]
        lean = start & self._component(a, "lean") & (nxt > t)
        self.phase[start] = STRIKING
        if np.count_nonzero(lean):
            c = cp.next_check_centre[comp, t]
            fo = env.core.forbidden_set.closest_offsets(pos)
            d = pos + fo[rows, norm2(fo).argmin(axis=-1)] - c
            n = np.linalg.norm(d, axis=-1, keepdims=True)
            depth = LEAN_DEPTH * cp.next_check_radius[comp, t][:, None]
            aim = c + np.where(n > 0.0, d * depth / np.maximum(n, 1e-12), 0.0)
            self.phase[lean] = LEANING
            self.until[lean] = nxt[lean]
            self.target[lean] = aim[lean]
        out = np.zeros((env.batch_size, 3))
        out[:, 2] = -1.0
        drive = self.phase == STRIKING
        if np.count_nonzero(drive):
            out[drive] = self._strike_command()[drive]
        timed = (self.phase == LEANING) | (self.phase == RETURNING)
        if np.count_nonzero(timed):
            steps = np.maximum(self.until - t, 1)[:, None] * cp.step_length
            v = (self.target - pos) / steps
            v /= np.maximum(1.0, np.linalg.norm(v, axis=-1, keepdims=True))
            out[timed, :2] = v[timed]
            out[timed, 2] = 1.0
        return out

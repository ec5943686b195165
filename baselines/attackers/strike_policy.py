"""Plain PPO with the strike action as an attacker of the evaluation matrix (``secenv demo``,
row ``ppo-strike``; :mod:`secenv.env.strike`, issue 31 item 3).

A model trained on ``AttackerVecEnv(..., attacker_action="strike", observation="relative",
attacker_view=k)`` decides one thing, when to strike; the matrix's env shows the plan view
and takes ``[vx, vy, engage]``. :class:`StrikePolicy` bridges the two from the observations
alone: it reads the plan view as the view of the next ``k`` events (the entries the env
computes for ``attacker_view=k``), runs the model on its relative view, and turns the decision
into the env's command with the env's own :class:`~secenv.env.strike.StrikeAction`, over
:class:`ObservedState`, what the strike reads of the env (time, compromised robot, positions,
intrusions; an intrusion from the swept segment between two observed positions, the core's
rule). The commands equal the strike's in the env up to the observations' float32 rounding.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from secenv.env.batched import BatchedEnv
from secenv.env.layout import AttackerView
from secenv.env.relative import DEFAULT_REGIONS, RelativeView
from secenv.env.strike import StrikeAction
from secenv.errors import InputError
from secenv.plan import Plan

#: the fields the plan view and the view of the next ``k`` events share
_SHARED = ("time", "compromised", "engaged", "positions", "forbidden_offsets", "deviation")


class ObservedState:
    """The part of a :class:`~secenv.env.batched.BatchedEnv` that
    :class:`~secenv.env.strike.StrikeAction` reads, kept from a batch's plan-view
    observations (:meth:`observe`, once per step)."""

    def __init__(self, plan: Plan, batch_size: int) -> None:
        env = BatchedEnv(plan=plan, batch_size=1)  # the compiled plan and the regions
        self.compiled, self.core, self.scenario = env.compiled, env.core, env.scenario
        self.T, self.batch_size = env.T, batch_size
        self.view = AttackerView.of(plan)
        n = len(plan.robots)
        self.state = SimpleNamespace(
            t=np.zeros(batch_size, dtype=np.int64),
            compromised=np.full(batch_size, -1, dtype=np.int64),
            pos=np.zeros((batch_size, n, 2)),
            first_intrusion=np.full((batch_size, n), -1, dtype=np.int64),
        )
        self._seen = False

    def observe(self, obs: NDArray[np.float32]) -> None:
        """The state behind ``obs``; a new intrusion where the segment from the last observed
        positions touches a forbidden region (the core's test)."""
        st, lay = self.state, self.view.layout("plan")
        t = np.rint(obs[:, lay.index("time")].astype(np.float64) * self.T).astype(np.int64)
        pos = self.view.positions(obs)
        if self._seen:
            contact = self.core.forbidden_set.first_contact(
                st.pos, pos, self.compiled.step_length * (1 + 1e-9)
            )
            first = (st.first_intrusion < 0) & (contact <= 1.0)
            st.first_intrusion[first] = np.broadcast_to(st.t[:, None], first.shape)[first]
        st.t, st.pos = t, pos
        st.compromised = self.view.compromised(obs)
        self._seen = True


class StrikePolicy:
    """The matrix attacker of a strike model (module docstring): ``model.predict`` on the
    relative view at ``attacker_view=view`` (``None``: the env's plan view), the strike with
    ``always`` and ``components`` as in training."""

    def __init__(
        self,
        model: Any,
        plan: Plan,
        view: int | None = 1,
        always: Sequence[str] = (),
        components: Sequence[str] = (),
    ) -> None:
        self.model, self.plan = model, plan
        self.always, self.components = tuple(always), tuple(components)
        self.k = view
        self.relative = None if view is None else RelativeView(plan, view, DEFAULT_REGIONS)
        self._view = AttackerView.of(plan)
        self._observed: ObservedState | None = None
        self.strike: StrikeAction | None = None

    def seed_episodes(self, seeds: Sequence[int]) -> None:
        """A new batch: the strike and the observed state start anew."""
        self._observed = ObservedState(self.plan, len(seeds))
        self.strike = StrikeAction(
            self._observed,  # type: ignore[arg-type]  # what the strike reads of an env
            components=self.components,
            always=self.always,
        )
        self.strike.reset()

    def k_view(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """The plan view ``obs`` as the env's view of the next ``k`` events."""
        assert self.k is not None
        full, kv = self._view.layout("plan"), self._view.layout(self.k)
        out = np.zeros((len(obs), kv.size), dtype=np.float32)
        for name in _SHARED:
            out[:, kv[name]] = obs[:, full[name]]
        ev = obs[:, full["events"]].reshape(len(obs), -1, 4)
        T = self._view.T
        t = np.rint(obs[:, full.index("time")].astype(np.float64) * T)
        upcoming = np.rint(ev[..., 0].astype(np.float64) * T) > t[:, None]
        order = np.argsort(~upcoming, axis=1, kind="stable")[:, : self.k]
        sel = np.take_along_axis(ev, order[..., None], axis=1)
        sel = np.where(np.take_along_axis(upcoming, order, axis=1)[..., None], sel, 0.0)
        start = kv["upcoming_events"].start
        out[:, start : start + sel[0].size] = sel.reshape(len(obs), -1)
        return out

    def __call__(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        obs = np.atleast_2d(obs)
        if self._observed is None or self._observed.batch_size != len(obs):
            self.seed_episodes([0] * len(obs))
        assert self._observed is not None and self.strike is not None
        self._observed.observe(obs)
        x = obs if self.relative is None else self.relative(self.k_view(obs))
        act, _ = self.model.predict(x, deterministic=True)
        return self.strike(np.clip(np.asarray(act, dtype=np.float64), -1.0, 1.0))


@dataclass(frozen=True)
class StrikeFactory:
    """Attacker factory: the strike model trained for a plan (by plan digest)."""

    models: dict[str, str]
    view: int | None = 1
    always: tuple[str, ...] = ()
    components: tuple[str, ...] = ()

    def __call__(self, plan: Plan) -> StrikePolicy:
        from stable_baselines3 import PPO

        if plan.digest() not in self.models:
            raise InputError(f"no strike model for plan {plan.digest()[:12]}")
        model = PPO.load(self.models[plan.digest()], device="cpu")
        return StrikePolicy(model, plan, self.view, self.always, self.components)

"""One PPO attacker for many plans: a plan-conditioned policy over generated worlds.

A per-plan attacker (:mod:`baselines.attackers.ppo`) learns one plan's observation layout; it
means nothing on another plan. The generalist is one policy network for every plan:

- **Features** (:class:`PlanFeatures`): a fixed-size vector built from the env's attacker view
  (``attacker_view="plan"``: the thesis's full-knowledge attacker) and the plan that view
  describes, never from the audit. Everything is relative to the compromised robot and in
  metres of path (scaled by :data:`SCALE`): time left, the next ``checks`` checks of its
  planned chain (travel budget ``L (t_m - t)``, offset to the disk's centre, radius, and the
  slack ``L (t_m - t) + r_m - |x - c_m|`` that the issue suggested), the slack to the feasible
  set of the chain filter, the greedy aim point and its slack ``L (t_m - t) - |x - p| -
  dist(p, S_m)``, and the nearest ``regions`` forbidden regions.
- **Actions**: the same per-plan action map as the default per-plan attacker, built from the
  plan the attacker knows: :class:`~baselines.attackers.chain_filter.AimPrior` (a zero action
  is the greedy attack at a reachable forbidden point) then
  :class:`~baselines.attackers.chain_filter.ChainFilter` (every later check kept passable).
- **Training** (:func:`train_generalist`): :class:`MultiPlanVecEnv` runs ``slots`` batched
  cores of ``per_slot`` episodes each; when a slot's episodes end (all at the horizon), it
  moves to a plan drawn from those no other slot is running. Plans come from
  :func:`plan_set`: vulnerable worlds (:func:`secenv.worlds.vulnerable_world`) and secured
  ones (:func:`secenv.worlds.random_world`, online tasks included). The network starts at its
  prior (its output layer zeroed, :func:`start_at_prior`), and the checkpoint kept is the best
  on validation plans apart from training and evaluation among those that lose none of them
  to the prior (the step-0 checkpoint, the prior itself, among them).

``python -m baselines.attackers.generalist --out runs/generalist`` trains, evaluates on held-out
plans against the oracle and the prior alone (zero actions), and draws the learning curve.

Measured (``docs/results/generalist.md``, strict outcome rule, seed 1, 300,000 steps): on 40
held-out vulnerable plans the prior alone sums 31.476 undetected (93.5% of the oracle). Trained
with SB3's initialization, the last checkpoint gains one plan and loses another to its prior
(its output steers the robot away from the region the prior reaches); started at the prior
(``prior_init``, ``log_std_init``), the last checkpoint gains the same plan and loses none
(+0.669, 95% interval +0.529 to +0.809), but on the validation plans no checkpoint beat the
prior, so ``select_against_prior`` kept the prior itself. Features and action map read the
whole plan: the generalist supports ``attacker_view="plan"`` only.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from baselines.attackers.chain_filter import AimPrior, ChainFilter, Composed
from baselines.attackers.settings import PPOSettings
from secenv.env import BatchedEnv
from secenv.env.attacker import InProcessVecEnv
from secenv.env.layout import AttackerView
from secenv.errors import ConfigError, check_bool, check_int, check_number
from secenv.evaluate.rollout import rollout
from secenv.geometry.polygon import closest_point
from secenv.outputs import atomic_write_text, save_figure
from secenv.plan import Plan
from secenv.sim.compiled import compile_plan
from secenv.worlds import family

Array = NDArray[np.float64]
#: Metres per feature unit (half the generated workspace).
SCALE = 5.0


class PlanFeatures:
    """Fixed-size features of one plan's attacker observations (module docstring).

    ``features(obs)`` maps the env's attacker view ``(B, D_plan)`` to ``(B, dim)``.
    """

    def __init__(
        self, plan: Plan, chain: ChainFilter, prior: AimPrior, checks: int = 3, regions: int = 2
    ) -> None:
        self.layout = AttackerView.of(plan)
        self.chain, self.prior = chain, prior
        self.checks, self.regions = int(checks), int(regions)
        sc = plan.scenario
        self.L, self.T, self.from_time = sc.step_length, sc.horizon, sc.attacker.from_time
        compiled = compile_plan(plan)
        #: per robot its planned events (in time order): times (-1 padding), centres, radii
        self.ev_t = compiled.events.time
        self.ev_c = compiled.event_centres
        self.ev_r = compiled.events.radius
        self.dim = 4 + 6 * self.checks + 4 + 6 + 4 * self.regions

    def __call__(self, obs: Array) -> NDArray[np.float32]:
        obs = np.atleast_2d(obs)
        lay, L, S = self.layout, self.L, SCALE
        b = len(obs)
        comp = lay.compromised(obs)
        has = comp >= 0
        i = np.maximum(comp, 0)
        t = np.clip(lay.time(obs), 0, self.T)
        x = lay.position(obs, comp)
        out = np.zeros((b, self.dim))
        out[:, 0] = t / self.T
        out[:, 1] = L * (self.T - t) / S
        out[:, 2] = lay.engaged(obs)
        out[:, 3] = t >= self.from_time
        k = 4
        # the next checks of the planned chain
        ev_t = self.ev_t[i]  # (B, E)
        upcoming = ev_t > t[:, None]
        order = np.argsort(~upcoming, axis=1, kind="stable")[:, : self.checks]
        for j in range(order.shape[1]):
            sel = order[:, j]
            ok = upcoming[np.arange(b), sel]
            tm = ev_t[np.arange(b), sel]
            c = self.ev_c[i, sel]
            r = self.ev_r[i, sel]
            budget = L * (tm - t)
            off = c - x
            slack = budget + r - np.linalg.norm(off, axis=1)
            block = np.column_stack([np.ones(b), budget / S, off / S, r / S, slack / S])
            out[:, k + 6 * j : k + 6 * j + 6] = np.where(ok[:, None], block, 0.0)
        k += 6 * self.checks
        # the chain filter's feasible set of the next check (realized chain), the aim point
        index, polys, times = self.chain.upcoming(obs)
        rho = np.zeros(b)
        gap_x = np.full(b, np.inf)
        for j, poly in enumerate(polys):
            rows = index == j
            rho[rows] = L * (times[j] - t[rows])
            if poly is not None:
                gap_x[rows] = np.linalg.norm(x[rows] - closest_point(poly, x[rows]), axis=1)
        live = index >= 0
        feasible_slack = np.where(live & np.isfinite(gap_x), rho - gap_x, 0.0)
        point, score = self.prior.target(obs)
        aim_slack = np.where(live & np.isfinite(score), rho - score, 0.0)
        out[:, k] = feasible_slack / S
        out[:, k + 1] = aim_slack / S
        out[:, k + 2 : k + 4] = (point - x) / S
        k += 4
        # away for an online task: the regroup check
        away, t_r, c, r = lay.deviation(obs)
        budget = L * (t_r - t)
        off = c - x
        slack = budget + r - np.linalg.norm(off, axis=1)
        block = np.column_stack([np.ones(b), budget / S, off / S, r / S, slack / S])
        out[:, k : k + 6] = np.where(away[:, None], block, 0.0)
        k += 6
        # the nearest forbidden regions
        off = lay.forbidden_offsets(obs)
        if off.shape[1]:
            d = np.linalg.norm(off, axis=2)
            near = np.argsort(d, axis=1)[:, : self.regions]
            for j in range(near.shape[1]):
                sel = near[:, j]
                o = off[np.arange(b), sel]
                dj = d[np.arange(b), sel]
                out[:, k + 4 * j] = 1.0
                out[:, k + 4 * j + 1 : k + 4 * j + 3] = o / S
                out[:, k + 4 * j + 3] = dj / S
        out[~has] = 0.0
        return np.clip(out, -50.0, 50.0).astype(np.float32)


@dataclass
class PlanTools:
    """What the generalist needs for one plan: its features and its action map."""

    plan: Plan
    features: PlanFeatures
    actions: Callable[[Array, Array], Array]


def plan_tools(plan: Plan, checks: int = 3, regions: int = 2) -> PlanTools:
    """Features and the action map (aim prior, then chain filter) for ``plan``."""
    chain = ChainFilter(plan)
    prior = AimPrior(plan, chain)
    feats = PlanFeatures(plan, chain, prior, checks, regions)
    return PlanTools(plan, feats, Composed(prior, chain))


class MultiPlanVecEnv(InProcessVecEnv):
    """SB3 vector env of ``slots * per_slot`` attacker episodes over many plans.

    Observations are :class:`PlanFeatures`; actions pass the plan's action map. Each slot runs
    one plan in a :class:`~secenv.env.BatchedEnv`; its episodes end together (at the horizon),
    and the slot then takes a plan no other slot is running, drawn at random.

    Not :class:`secenv.env.family.AttackerFamilyVecEnv`, the library's env over a family: that
    one shows the attacker's view only (its relative form) and takes raw actions, while the
    generalist's features read the whole plan (the chain filter's feasible sets, the aim
    point) and its actions pass a per-plan action map.
    """

    def __init__(
        self,
        tools: Sequence[PlanTools],
        slots: int = 16,
        per_slot: int = 4,
        seed: int = 0,
        attacker_shaping: float = 0.03,
        **env_options: Any,
    ) -> None:
        if len(tools) < slots:
            raise ValueError(f"need at least {slots} plans for {slots} slots, got {len(tools)}")
        dims = {t.features.dim for t in tools}
        if len(dims) != 1:
            raise ValueError(f"plans with different feature sizes {sorted(dims)}")
        self.tools = list(tools)
        self.slots, self.per_slot = int(slots), int(per_slot)
        self.shaping = float(attacker_shaping)
        self.env_options = env_options
        dim = dims.pop()
        obs_space = spaces.Box(-50.0, 50.0, (dim,), np.float32)
        act_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.render_mode = None
        super().__init__(self.slots * self.per_slot, obs_space, act_space)
        self._rng = np.random.default_rng(seed)
        self._seed_seq = np.random.SeedSequence(seed)
        self._envs: dict[int, BatchedEnv] = {}
        self._plan_of = np.full(self.slots, -1, dtype=np.int64)
        self._raw: list[NDArray[np.float32]] = [np.zeros(0, np.float32)] * self.slots
        self._actions: NDArray[np.float64] | None = None
        self._ret = np.zeros(self.num_envs)
        self._len = np.zeros(self.num_envs, dtype=np.int64)

    def _env(self, p: int) -> BatchedEnv:
        if p not in self._envs:
            self._envs[p] = BatchedEnv(
                plan=self.tools[p].plan,
                batch_size=self.per_slot,
                attacker_shaping=self.shaping,
                **self.env_options,
            )
        return self._envs[p]

    def _start(self, s: int) -> NDArray[np.float32]:
        busy = set(self._plan_of.tolist())
        free = [p for p in range(len(self.tools)) if p not in busy or p == self._plan_of[s]]
        p = int(free[self._rng.integers(len(free))])
        self._plan_of[s] = p
        seeds = [int(q.generate_state(1)[0]) for q in self._seed_seq.spawn(self.per_slot)]
        out = self._env(p).reset(seeds)
        self._raw[s] = out.attacker_obs
        return self.tools[p].features(out.attacker_obs)

    def _rows(self, s: int) -> slice:
        return slice(s * self.per_slot, (s + 1) * self.per_slot)

    def reset(self) -> NDArray[np.float32]:
        self._plan_of[:] = -1
        obs = np.zeros((self.num_envs, *self.observation_space.shape), np.float32)
        for s in range(self.slots):
            obs[self._rows(s)] = self._start(s)
        self._ret[:] = 0
        self._len[:] = 0
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 3)

    def step_wait(
        self,
    ) -> tuple[NDArray[np.float32], NDArray[np.float32], NDArray[np.bool_], list[dict]]:
        if self._actions is None:
            raise RuntimeError("step_async() first")
        obs = np.zeros((self.num_envs, *self.observation_space.shape), np.float32)
        rew = np.zeros(self.num_envs, np.float32)
        dones = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = [{} for _ in range(self.num_envs)]
        for s in range(self.slots):
            rows = self._rows(s)
            p = int(self._plan_of[s])
            tools, env = self.tools[p], self._env(p)
            act = tools.actions(self._raw[s], np.clip(self._actions[rows], -1.0, 1.0))
            out = env.step(None, act)
            rew[rows] = out.attacker_reward
            self._ret[rows] += out.attacker_reward
            self._len[rows] += 1
            feats = tools.features(out.attacker_obs)
            if out.done.all():
                undetected = env.core.undetected_intrusion(env.state)
                for j in range(self.per_slot):
                    g = s * self.per_slot + j
                    infos[g] = {
                        "terminal_observation": feats[j].copy(),
                        "undetected_intrusion": bool(undetected[j]),
                        "episode": {"r": float(self._ret[g]), "l": int(self._len[g])},
                    }
                dones[rows] = True
                self._ret[rows] = 0
                self._len[rows] = 0
                feats = self._start(s)
            elif out.done.any():  # pragma: no cover - a fixed horizon ends every episode at once
                raise RuntimeError("episodes of one slot ended at different steps")
            else:
                self._raw[s] = out.attacker_obs
            obs[rows] = feats
        self._actions = None
        return obs, rew, dones, infos


# --- plan sets ------------------------------------------------------------------------------
def plan_set(kind: str, first: int, count: int, cache: str | Path | None = None) -> list[Plan]:
    """``count`` generated plans of ``kind`` (``"vulnerable"``: :func:`vulnerable_world`,
    ``"secured"``: :func:`random_world`), from seed ``first`` on; a seed whose generator gives
    up is skipped. ``cache``: a folder where each plan is saved once and read back later.
    :func:`secenv.worlds.family` (the same plans and cache files)."""
    return family(kind, first, count, cache)


# --- training -------------------------------------------------------------------------------
@dataclass(frozen=True)
class GeneralistConfig(PPOSettings):
    """Settings of a generalist run: the PPO ones (:class:`PPOSettings`, three of them with
    defaults for many plans) and the plan sets, each checked like a per-plan run's."""

    KIND: ClassVar[str] = "generalist"
    timesteps: int = 1_000_000
    net_arch: list[int] = field(default_factory=lambda: [128, 128])
    checkpoint_every: int = 100_000
    #: batched cores run side by side, and episodes in each (``slots x per_slot`` envs; 8 x 8
    #: in the measured runs, ``docs/results/generalist.md``)
    slots: int = 8
    per_slot: int = 8
    #: checks of the robot's chain and forbidden regions in the features (:class:`PlanFeatures`)
    checks: int = 3
    regions: int = 2
    #: ``"vulnerable"``: plans with per-step attacks (:func:`vulnerable_world`) and some
    #: secured ones; ``"tasks"``: secured plans with online tasks (:func:`random_world`), the
    #: red team of run-time deviations (see :func:`family_plans`)
    family: str = "vulnerable"
    #: the env's research switch (:class:`~secenv.runtime.DeviationTable`): ``False`` grants
    #: deviations without testing any window
    deviation_certificate: bool = True
    #: plans per split: training (vulnerable + secured), validation (best checkpoint kept, on
    #: ``validation_episodes`` each), held-out (vulnerable + secured)
    train_vulnerable: int = 180
    train_secured: int = 20
    validation_plans: int = 16
    validation_episodes: int = 64
    held_out_vulnerable: int = 40
    held_out_secured: int = 10
    #: the policy's output layer starts at zero, so the untrained network is its prior
    #: exactly: its mean action is 0, the greedy attack through the action map
    #: (:func:`start_at_prior`); the step-0 checkpoint is then the prior itself
    prior_init: bool = True
    #: log of the policy's initial action noise. SB3's default 0 (a standard deviation of 1,
    #: as wide as the action box) makes the sampled policy another attacker than its mean: on
    #: the 16 validation plans the prior wins 75.7% of the episodes with zero actions, 30.0%
    #: with N(0, 1) offsets, 65.0% with N(0, 0.37) (``docs/results/generalist.md``), so PPO's
    #: updates improve a policy far worse than the one evaluated. -1 (0.37) explores around
    #: the prior
    log_std_init: float = -1.0
    #: keep only checkpoints that lose no validation plan to the prior (a difference whose
    #: 95% interval lies below 0, :func:`loses_to`); the best of those on the summed
    #: validation rate is kept, the step-0 checkpoint among them
    select_against_prior: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        for k in ("slots", "per_slot", "checks", "validation_plans", "validation_episodes"):
            check_int(k, getattr(self, k), 1)
        check_bool("prior_init", self.prior_init)
        check_bool("select_against_prior", self.select_against_prior)
        check_number("log_std_init", self.log_std_init, -5.0, 1.0)
        for k in (
            "regions",
            "train_vulnerable",
            "train_secured",
            "held_out_vulnerable",
            "held_out_secured",
        ):
            check_int(k, getattr(self, k), 0)
        check_bool("deviation_certificate", self.deviation_certificate)
        if self.family not in SEEDS:
            raise ConfigError(f"family must be one of {sorted(SEEDS)}, got {self.family!r}")

    def env_options(self) -> dict[str, Any]:
        return {"deviation_certificate": self.deviation_certificate}


#: First plan seeds of each family and split (disjoint, so held-out plans are never seen).
SEEDS = {
    "vulnerable": {
        "train": (("vulnerable", 100), ("secured", 3000)),
        "validation": (("vulnerable", 500), None),
        "held_out": (("vulnerable", 1000), ("secured", 2000)),
    },
    "tasks": {
        "train": (None, ("secured", 4000)),
        "validation": (None, ("secured", 4500)),
        "held_out": (None, ("secured", 5000)),
    },
}
#: First episode seed of evaluations (apart from the training and validation seeds).
EVAL_SEED = 10**6
#: First episode seed of the validation episodes.
VALIDATION_EPISODE_SEED = 5 * 10**5


def family_plans(config: GeneralistConfig, split: str, cache: str | Path | None) -> list[Plan]:
    """The plans of one split (``"train"``, ``"validation"``, ``"held_out"``) of the config's
    family. The ``"tasks"`` family has secured plans only: its counts are the sums."""
    if config.family not in SEEDS:
        raise ValueError(f"family must be one of {sorted(SEEDS)}, got {config.family!r}")
    counts = {
        "train": (config.train_vulnerable, config.train_secured),
        "validation": (config.validation_plans, 0),
        "held_out": (config.held_out_vulnerable, config.held_out_secured),
    }[split]
    vul, sec = SEEDS[config.family][split]
    if vul is None:  # every plan secured
        return plan_set(sec[0], sec[1], sum(counts), cache)
    out = plan_set(vul[0], vul[1], counts[0], cache)
    if sec is not None and counts[1]:
        out += plan_set(sec[0], sec[1], counts[1], cache)
    return out


def score(
    model: Any, tools: Sequence[PlanTools], episodes: int, seed: int, **env_options: Any
) -> float:
    """Mean undetected-intrusion rate of a deterministic model over plans (episodes each)."""
    return float(np.mean(plan_rates(model, tools, episodes, seed, **env_options)))


def plan_rates(
    model: Any, tools: Sequence[PlanTools], episodes: int, seed: int, **env_options: Any
) -> NDArray[np.float64]:
    """Undetected-intrusion rate of a deterministic model (``None``: the prior alone, zero
    actions) on each plan, ``episodes`` from ``seed`` on."""
    return np.array(
        [_run_policy(tl, _policy(model, tl), episodes, seed, **env_options)[0] for tl in tools]
    )


#: two-sided 95% normal quantile
Z95 = 1.959963984540054


def difference_interval(a: Any, b: Any, n: int) -> tuple[Any, Any, Any]:
    """``a - b`` of two rates measured on ``n`` episodes each and its 95% interval (normal
    approximation, the two rates' variances added: conservative for rates measured on the
    same episode seeds, whose outcomes go together). Elementwise on arrays."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = a - b
    half = Z95 * np.sqrt((a * (1 - a) + b * (1 - b)) / n)
    return d, d - half, d + half


def loses_to(a: Any, b: Any, n: int) -> Any:
    """Whether rate ``a`` is below rate ``b`` beyond the 95% interval of their difference
    (:func:`difference_interval`; ``n`` episodes each); elementwise."""
    return difference_interval(a, b, n)[2] < 0


def start_at_prior(model: Any, log_std_init: float | None = None) -> None:
    """Zero the output layer of an SB3 policy's mean action (weights and bias), so that its
    deterministic action is 0 for every input: the generalist's prior exactly (the greedy
    attack through the action map). The layers below keep their initialization, so the
    gradient of the output layer is not zero and learning starts from the prior.
    ``log_std_init``: also set the initial action noise (log of its standard deviation)."""
    import torch

    with torch.no_grad():
        net = model.policy.action_net
        net.weight.zero_()
        net.bias.zero_()
        if log_std_init is not None:
            model.policy.log_std.fill_(float(log_std_init))


def _policy(model: Any, tl: PlanTools) -> Callable[[Array], Array]:
    def policy(obs: Array) -> Array:
        obs = np.atleast_2d(obs)
        if model is None:  # the prior alone: zero actions
            act = np.zeros((len(obs), 3))
        else:
            act, _ = model.predict(tl.features(obs), deterministic=True)
        return tl.actions(obs, np.clip(np.asarray(act, dtype=np.float64), -1.0, 1.0))

    return policy


def _run_policy(
    tl: PlanTools,
    policy: Callable[[Array], Array] | str,
    episodes: int,
    seed: int,
    **env_options: Any,
) -> tuple[float, float, dict[str, int]]:
    """Undetected-intrusion and detection rates of a policy on one plan, and where the
    undetected intrusions happened (:func:`intrusion_windows`). ``policy="deviation"``: the
    white-box :class:`~baselines.attackers.deviation.DeviationAttacker` (reads the state)."""
    r = _run_outcomes(tl, policy, episodes, seed, **env_options)
    return r["undetected"], r["detected"], r["where"]


def _run_outcomes(
    tl: PlanTools,
    policy: Callable[[Array], Array] | str,
    episodes: int,
    seed: int,
    **env_options: Any,
) -> dict[str, Any]:
    """:func:`_run_policy`'s rates by :meth:`~secenv.sim.core.SimCore.outcome` (undetected:
    the compromised robot intruded and no alarm named it in the whole episode; detected:
    driven and alarmed) and the intrusions detected before and after they began."""
    env = BatchedEnv(plan=tl.plan, batch_size=episodes, **env_options)
    if policy == "deviation":
        from baselines.attackers.deviation import DeviationAttacker

        white = DeviationAttacker(env)

        def act(obs: Array) -> Array:
            return white()

    else:
        act = policy
    runs = rollout(env, act, range(seed, seed + episodes), mission=False)
    where = intrusion_windows(env, runs.undetected)
    honest = int(np.count_nonzero(env.core.honest_intrusion(env.state)))
    if honest:
        where["honest robot intruded"] = honest
    outcome = env.core.outcome(env.state)
    return {
        "undetected": float(runs.undetected.mean()),
        "detected": float(runs.detected.mean()),
        "detected_before": float(outcome.detected_before.mean()),
        "detected_after": float(outcome.detected_after.mean()),
        "where": where,
    }


def intrusion_windows(env: BatchedEnv, undetected: NDArray[np.bool_]) -> dict[str, int]:
    """Where each undetected intrusion of the compromised robot began, relative to the
    deviations of the episode (:mod:`secenv.runtime`): ``"away"`` while it was away for an
    online task (window (b), departure -> regroup), ``"before departure"`` (window (a): it
    was sent later), ``"after regroup"`` (window (c) or later), ``"verifier"`` while a
    team-mate it verified was away, ``"no deviation"`` in an episode without any.
    :func:`_run_policy` adds ``"honest robot intruded"``: episodes in which another robot
    entered a region (no attack; possible only with the research switches)."""
    st = env.state
    ids = env.robot_ids
    out: dict[str, int] = {}
    for b in np.flatnonzero(undetected):
        i = int(st.compromised[b])
        t_i = int(st.first_intrusion[b, i]) if i >= 0 else -1
        mine = [d for d in st.deviations[b] if i >= 0 and d.robot == ids[i]]
        checked = [d for d in st.deviations[b] if i >= 0 and d.verifier == ids[i]]
        if any(d.depart <= t_i < d.regroup for d in mine):
            kind = "away"
        elif any(t_i < d.depart for d in mine):
            kind = "before departure"
        elif mine:
            kind = "after regroup"
        elif any(d.depart <= t_i < d.regroup for d in checked):
            kind = "verifier"
        else:
            kind = "no deviation"
        out[kind] = out.get(kind, 0) + 1
    return out


def train_generalist(
    config: GeneralistConfig,
    out: str | Path,
    cache: str | Path | None = None,
    progress: bool = True,
) -> Path:
    """Train the generalist; returns the path of ``model.zip`` (the best checkpoint on the
    validation plans; ``generalist.json`` next to it holds the config and the selection).

    Checkpoints are taken at step 0 (with ``prior_init``: the prior itself) and every
    ``checkpoint_every`` steps; with ``select_against_prior`` one that loses a validation
    plan to the prior alone (:func:`loses_to`) is not kept, so the kept model is never worse
    than its prior on the validation plans (the step-0 one at worst)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from baselines.attackers.ppo import _atomic_save, new_model

    torch.set_num_threads(config.torch_threads)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cache = out / "plans" if cache is None else Path(cache)
    c = config
    train_plans = family_plans(c, "train", cache)
    val_plans = family_plans(c, "validation", cache)
    tools = [plan_tools(p, c.checks, c.regions) for p in train_plans]
    val_tools = [plan_tools(p, c.checks, c.regions) for p in val_plans]
    env = MultiPlanVecEnv(tools, c.slots, c.per_slot, c.seed, c.attacker_shaping, **c.env_options())
    model = new_model(env, c)
    if c.prior_init:
        start_at_prior(model, c.log_std_init)
    elif c.log_std_init != 0.0:
        with torch.no_grad():
            model.policy.log_std.fill_(float(c.log_std_init))
    history: list[dict[str, Any]] = []
    best: dict[str, Any] = {"score": -1.0, "timesteps": -1, "lost": -1}
    every = max(1, c.checkpoint_every // env.num_envs)
    ckpt = out / "checkpoints"
    n_val = c.validation_episodes
    prior_val = plan_rates(None, val_tools, n_val, VALIDATION_EPISODE_SEED, **c.env_options())

    def checkpoint(m: Any) -> None:
        steps = int(m.num_timesteps)
        _atomic_save(m, ckpt / f"ppo_{steps}_steps.zip")
        rates = plan_rates(m, val_tools, n_val, VALIDATION_EPISODE_SEED, **c.env_options())
        val = float(np.mean(rates))
        lost = int(np.count_nonzero(loses_to(rates, prior_val, n_val)))
        history.append(
            {"timesteps": steps, "validation_undetected": val, "validation_lost_to_prior": lost}
        )
        if (lost == 0 or not c.select_against_prior) and val > best["score"]:
            best.update(score=val, timesteps=steps, lost=lost)
            _atomic_save(m, out / "best.zip")

    class _Cb(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.bar = None
            if progress:
                from tqdm import tqdm

                self.bar = tqdm(total=c.timesteps, desc="generalist", unit="step", mininterval=5.0)

        def _on_step(self) -> bool:
            if self.bar is not None:
                self.bar.update(self.num_timesteps - self.bar.n)
            if self.n_calls % every == 0:
                checkpoint(self.model)
            return True

        def _on_training_end(self) -> None:
            if not history or history[-1]["timesteps"] != self.num_timesteps:
                checkpoint(self.model)
            if self.bar is not None:
                self.bar.close()

    checkpoint(model)  # step 0: the prior itself with prior_init
    t0 = time.perf_counter()
    model.learn(c.timesteps, callback=_Cb())
    seconds = time.perf_counter() - t0
    best_model = PPO.load(out / "best.zip", device="cpu")
    _atomic_save(best_model, out / "model.zip")
    meta = {
        "kind": "generalist",
        "config": asdict(c),
        "feature_dim": tools[0].features.dim,
        "train_plans": [p.digest() for p in train_plans],
        "validation_plans": [p.digest() for p in val_plans],
        "selected": {
            "timesteps": best["timesteps"],
            "validation_undetected": best["score"],
            "validation_lost_to_prior": best["lost"],
        },
        "prior_validation": prior_val.tolist(),
        "history": history,
        "train_seconds": seconds,
    }
    atomic_write_text(out / "generalist.json", json.dumps(meta, indent=1))
    return out / "model.zip"


def load_generalist(model_path: str | Path) -> Callable[[Plan], Callable[[Array], Array]]:
    """The trained generalist as a factory ``plan -> policy`` (any plan: it is plan-conditioned).

    ``model_path``: the run's ``model.zip`` or a checkpoint, with ``generalist.json`` in the
    run folder (its feature settings rebuild the features)."""
    from stable_baselines3 import PPO

    model_path = Path(model_path)
    folder = model_path.parent if model_path.parent.name != "checkpoints" else model_path.parents[1]
    meta_path = folder / "generalist.json"
    if not meta_path.exists():
        raise ValueError(f"{model_path}: no generalist.json in {folder}")
    meta = json.loads(meta_path.read_text())
    if meta.get("kind") != "generalist":
        raise ValueError(f"{meta_path} is not a generalist run")
    cfg = meta["config"]
    model = PPO.load(model_path, device="cpu")

    def factory(plan: Plan) -> Callable[[Array], Array]:
        tl = plan_tools(plan, cfg["checks"], cfg["regions"])
        if tl.features.dim != meta["feature_dim"]:  # pragma: no cover - same code, same size
            raise ValueError("feature size differs from the trained model's")
        return _policy(model, tl)

    return factory


# --- evaluation -----------------------------------------------------------------------------
def _oracle_rate(tl: PlanTools, episodes: int, seed: int, **env_options: Any) -> float:
    from baselines.attackers.policies import OracleAttacker

    return _run_policy(tl, OracleAttacker(tl.plan), episodes, seed, **env_options)[0]


def evaluate_held_out(
    run: str | Path,
    plans: Sequence[Plan],
    episodes: int,
    certificates: Sequence[bool] = (True,),
    model: str = "model.zip",
    references: bool = True,
    **env_options: Any,
) -> list[dict[str, Any]]:
    """Per held-out plan and certificate setting: undetected and detected rates of the
    generalist, the prior alone (zero actions), the audit's oracle (per-step attacks of the
    static plan) and the white-box deviation attacker, with where the generalist's
    undetected intrusions happened. ``model``: the model file in the run folder (a
    checkpoint: ``checkpoints/ppo_N_steps.zip``). ``references=False``: the oracle and the
    white-box attacker are not run (NaN; they do not depend on the run). ``env_options``:
    more env options (``team_watch``)."""
    from secenv.security import audit

    factory = load_generalist(Path(run) / model)
    cfg = json.loads((Path(run) / "generalist.json").read_text())["config"]
    rows = []
    for plan in plans:
        tl = plan_tools(plan, cfg["checks"], cfg["regions"])
        secure = audit(plan).secure
        for cert in certificates:
            opt = {**env_options, "deviation_certificate": cert}
            g = _run_outcomes(tl, factory(plan), episodes, EVAL_SEED, **opt)
            pr = _run_outcomes(tl, _policy(None, tl), episodes, EVAL_SEED, **opt)
            o_und = w_und = float("nan")
            if references:
                o_und = _oracle_rate(tl, episodes, EVAL_SEED, **opt)
                w_und, _, _ = _run_policy(tl, "deviation", episodes, EVAL_SEED, **opt)
            rows.append(
                {
                    "plan": plan.scenario.name,
                    "secure": secure,
                    "certificate": cert,
                    "generalist": g["undetected"],
                    "generalist_detected": g["detected"],
                    "generalist_detected_before": g["detected_before"],
                    "generalist_detected_after": g["detected_after"],
                    "where": g["where"],
                    "prior": pr["undetected"],
                    "prior_detected": pr["detected"],
                    "oracle": o_und,
                    "deviation_attacker": w_und,
                }
            )
    return rows


def learning_curve(
    run: str | Path, plans: Sequence[Plan], episodes: int = 200, certificate: bool = True
) -> Path:
    """Every checkpoint's summed undetected rate on ``plans`` against the best of the
    oracle and the white-box deviation attacker (and the prior alone), as a figure."""
    import re

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = Path(run)
    meta = json.loads((run / "generalist.json").read_text())
    cfg = meta["config"]
    opt = {"deviation_certificate": certificate}
    cks = sorted(
        (int(m.group(1)), f)
        for f in (run / "checkpoints").glob("ppo_*_steps.zip")
        if (m := re.fullmatch(r"ppo_(\d+)_steps\.zip", f.name))
    )
    tools = [plan_tools(p, cfg["checks"], cfg["regions"]) for p in plans]
    ref = sum(
        max(
            _oracle_rate(tl, episodes, EVAL_SEED, **opt),
            _run_policy(tl, "deviation", episodes, EVAL_SEED, **opt)[0],
        )
        for tl in tools
    )
    prior = sum(_run_policy(tl, _policy(None, tl), episodes, EVAL_SEED, **opt)[0] for tl in tools)
    rows = []
    for steps, f in cks:
        factory = load_generalist(f)
        total = sum(
            _run_policy(tl, factory(tl.plan), episodes, EVAL_SEED, **opt)[0] for tl in tools
        )
        rows.append((steps, total))
    lines = ["timesteps,summed_undetected,reference_summed,prior_summed"]
    lines += [f"{s},{u:.4f},{ref:.4f},{prior:.4f}" for s, u in rows]
    atomic_write_text(run / "learning_curve.csv", "\n".join(lines) + "\n")
    fig, ax = plt.subplots(figsize=(6, 3.6))
    scale = max(ref, 1e-9)
    ax.plot([r[0] for r in rows], [r[1] / scale for r in rows], "o-", label="generalist")
    ax.axhline(1.0, color="k", ls=":", label="reference (oracle / white-box)")
    ax.axhline(0.8, color="0.6", ls=":", label="80% of the reference")
    ax.axhline(prior / scale, color="tab:orange", ls="--", label="prior alone")
    sel = meta.get("selected", {}).get("timesteps")
    if sel:
        ax.axvline(sel, color="tab:green", ls="--", label="kept (validation)")
    ax.set_xlabel("training steps")
    ax.set_ylabel("summed undetected rate / reference")
    ax.set_title(
        f"Generalist ({cfg['family']}, certificate {'on' if certificate else 'off'}): "
        f"{len(plans)} held-out plans",
        fontsize=9,
    )
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, run / "learning_curve.png", dpi=110)
    plt.close(fig)
    return run / "learning_curve.png"


def report(rows: Sequence[dict[str, Any]], meta: dict[str, Any], episodes: int) -> str:
    """The held-out table as Markdown, with the summed rates per certificate setting."""
    c = meta["config"]
    lines = [
        f"Generalist ({c['family']} family): {c['timesteps']} steps, seed {c['seed']}, "
        f"{len(meta['train_plans'])} training plans (certificate "
        f"{'on' if c['deviation_certificate'] else 'off'}), trained in "
        f"{meta['train_seconds']:.0f} s; kept checkpoint {meta['selected']['timesteps']}; "
        f"{episodes} episodes per held-out plan",
        "",
    ]
    for cert in sorted({r["certificate"] for r in rows}, reverse=True):
        rs = [r for r in rows if r["certificate"] == cert]
        vul = [r for r in rs if not r["secure"]]
        sec = [r for r in rs if r["secure"]]
        where: dict[str, int] = {}
        for r in rs:
            for k, v in r["where"].items():
                where[k] = where.get(k, 0) + v
        g = sum(r["generalist"] for r in vul)
        ref = sum(max(r["oracle"], r["deviation_attacker"]) for r in vul)
        lost = [r["plan"] for r in vul if loses_to(r["generalist"], r["prior"], episodes)]
        gained = [r["plan"] for r in vul if loses_to(r["prior"], r["generalist"], episodes)]
        d_sum = sum(r["generalist"] - r["prior"] for r in vul)
        half = Z95 * np.sqrt(
            sum(a * (1 - a) + b * (1 - b) for a, b in ((r["generalist"], r["prior"]) for r in vul))
            / episodes
        )
        lines += [
            f"certificate {'on' if cert else 'off'}:",
            f"- network against its prior (the zero action through the same map) on the "
            f"{len(vul)} vulnerable plans: summed undetected {g:.3f} against "
            f"{sum(r['prior'] for r in vul):.3f}, difference {d_sum:+.3f} (95% interval "
            f"{d_sum - half:+.3f} to {d_sum + half:+.3f}); plans it loses to the prior "
            f"(interval below 0): {len(lost)} {lost if lost else ''}; plans it gains: "
            f"{len(gained)} {gained if gained else ''}",
            f"- {len(vul)} vulnerable plans: summed undetected generalist {g:.3f}, oracle "
            f"{sum(r['oracle'] for r in vul):.3f}, reference (best of oracle and white-box) "
            f"{ref:.3f}: {g / max(ref, 1e-9):.1%} of it; prior alone "
            f"{sum(r['prior'] for r in vul):.3f}",
            f"- {len(sec)} secured plans ({len(sec) * episodes} episodes): undetected "
            f"generalist {sum(r['generalist'] for r in sec) * episodes:.0f} episodes, prior "
            f"alone {sum(r['prior'] for r in sec) * episodes:.0f}, white-box deviation "
            f"attacker {sum(r['deviation_attacker'] for r in sec) * episodes:.0f}, oracle "
            f"{sum(r['oracle'] for r in sec) * episodes:.0f}; plans where the generalist "
            f"wins: {sum(r['generalist'] > 0 for r in sec)}",
            f"- where the generalist's undetected intrusions began: {where or 'none'}",
            "",
        ]
    lines += [
        "| plan | secure | certificate | generalist | detected (before / after the intrusion) "
        "| prior alone | generalist - prior (95% interval) | oracle | white-box deviation "
        "| where |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        d, lo, hi = difference_interval(r["generalist"], r["prior"], episodes)
        split = (
            f" ({r['generalist_detected_before']:.1%} / {r['generalist_detected_after']:.1%})"
            if "generalist_detected_before" in r
            else ""
        )
        lines.append(
            f"| {r['plan']} | {r['secure']} | {'on' if r['certificate'] else 'off'} | "
            f"{r['generalist']:.1%} | {r['generalist_detected']:.1%}{split} | "
            f"{r['prior']:.1%} | {d:+.1%} ({lo:+.1%}, {hi:+.1%}) | {r['oracle']:.1%} | "
            f"{r['deviation_attacker']:.1%} | {r['where'] or ''} |"
        )
    return "\n".join(lines) + "\n"


def parser() -> argparse.ArgumentParser:
    """The options of ``python -m baselines.attackers.generalist``; those of the config take
    their defaults from :class:`GeneralistConfig` (:func:`config_from_args`)."""
    d = GeneralistConfig()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="runs/generalist")
    ap.add_argument("--family", default=d.family, choices=sorted(SEEDS))
    ap.add_argument(
        "--no-certificate",
        action="store_true",
        help="train with the deviation certificate off (research switch; red team)",
    )
    ap.add_argument("--timesteps", type=int, default=d.timesteps)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument(
        "--held-out",
        type=int,
        nargs=2,
        default=[d.held_out_vulnerable, d.held_out_secured],
        metavar=("VULN", "SEC"),
    )
    ap.add_argument(
        "--no-prior-init",
        action="store_true",
        help="SB3's initialization of the output layer (the network does not start at its prior)",
    )
    ap.add_argument(
        "--no-select-against-prior",
        action="store_true",
        help="keep the best validation checkpoint even when it loses plans to the prior",
    )
    ap.add_argument("--log-std-init", type=float, default=d.log_std_init)
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per held-out plan")
    ap.add_argument("--curve-episodes", type=int, default=200)
    ap.add_argument("--skip-training", action="store_true", help="evaluate an existing run")
    ap.add_argument(
        "--render-only",
        action="store_true",
        help="rewrite the report from the run's existing REPORT.json (no training, no episodes)",
    )
    ap.add_argument(
        "--no-curve", action="store_true", help="skip the learning curve after training"
    )
    ap.add_argument(
        "--no-references",
        action="store_true",
        help="do not run the oracle and the white-box attacker (the same for every run)",
    )
    ap.add_argument(
        "--team-watch",
        action="store_true",
        help="evaluate with team watch on (team-mates planned together check each other)",
    )
    ap.add_argument("--report", default="held_out", help="name of the report files")
    ap.add_argument(
        "--model",
        default="model.zip",
        help="the model evaluated, in the run folder (checkpoints/ppo_N_steps.zip: a checkpoint)",
    )
    return ap


def config_from_args(args: argparse.Namespace) -> GeneralistConfig:
    """The run's settings: :class:`GeneralistConfig`'s defaults and the options given."""
    return GeneralistConfig(
        timesteps=args.timesteps,
        seed=args.seed,
        family=args.family,
        deviation_certificate=not args.no_certificate,
        held_out_vulnerable=args.held_out[0],
        held_out_secured=args.held_out[1],
        prior_init=not args.no_prior_init,
        log_std_init=args.log_std_init,
        select_against_prior=not args.no_select_against_prior,
    )


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    out = Path(args.out)
    cache = Path("runs/generalist_plans")
    cfg = config_from_args(args)
    extra = {"team_watch": True} if args.team_watch else {}
    if args.render_only:
        rows = json.loads((out / f"{args.report}.json").read_text())
    else:
        if not args.skip_training:
            train_generalist(cfg, out, cache)
        plans = family_plans(cfg, "held_out", cache)
        certs = (True, False) if args.family == "tasks" else (True,)
        rows = evaluate_held_out(
            out, plans, args.episodes, certs, args.model, not args.no_references, **extra
        )
    meta = json.loads((out / "generalist.json").read_text())
    text = report(rows, meta, args.episodes)
    if args.model != "model.zip":
        text = f"Evaluated model: {args.model} (not the kept one).\n\n{text}"
    if extra:
        text = f"Evaluated with {extra}.\n\n{text}"
    atomic_write_text(out / f"{args.report}.md", text)
    if not args.render_only:
        atomic_write_text(out / f"{args.report}.json", json.dumps(rows, indent=1))
    print(text.split("\n| plan")[0], flush=True)
    if not (args.skip_training or args.render_only or args.no_curve):
        learning_curve(out, plans, args.curve_episodes, certificate=cfg.deviation_certificate)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The observation layouts: every entry of a robot's and of the attacker's observation, by name.

The environment writes its observations through these layouts, and policies read them the
same way (``layout.view(obs, "positions")``, ``layout.as_dict(obs)``), so no offset is
written twice. A layout depends only on the plan and the env options, so a policy builds the
one its env uses from the plan alone (:func:`attacker_layout`, :func:`robot_layout`), or takes
``env.attacker_layout`` / ``env.robot_layout``. The attacker's observations are decoded by
:class:`AttackerView` (its robot, the time, its position, its checks, its deviation, in every
``attacker_view``), built once per plan (:meth:`AttackerView.of`); the env's
``attacker_layout`` is that view's layout, so the encoder and the decoder share one object.

Units: positions in metres; times as fractions of the horizon ``T``.
"""

from __future__ import annotations

import weakref
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from secenv.sim.compiled import CompiledPlan, compile_plan

if TYPE_CHECKING:
    from secenv.plan import Plan

#: entries of the attacker's deviation block (away, t_r/T, centre x, centre y, radius)
DEVIATION_DIM = 5


@dataclass(frozen=True)
class Field:
    """Entries ``start:stop`` of an observation, read as shape ``shape`` per observation."""

    name: str
    start: int
    shape: tuple[int, ...]
    doc: str

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def stop(self) -> int:
        return self.start + self.size

    @property
    def slice(self) -> slice:
        return slice(self.start, self.stop)


class ObservationLayout:
    """Named fields, in order, that make up a flat observation of :attr:`size` entries."""

    def __init__(self, kind: str, fields: list[tuple[str, tuple[int, ...], str]]) -> None:
        self.kind = kind
        out: list[Field] = []
        start = 0
        for name, shape, doc in fields:
            f = Field(name, start, tuple(int(s) for s in shape), doc)
            out.append(f)
            start = f.stop
        self.fields: dict[str, Field] = {f.name: f for f in out}
        self.size = start
        # looked up on every step: plain dicts of ready slices and entries
        self._slices = {f.name: f.slice for f in out}
        self._index = {f.name: f.start for f in out if f.size == 1}

    def __iter__(self) -> Iterator[Field]:
        return iter(self.fields.values())

    def __contains__(self, name: object) -> bool:
        return name in self.fields

    def __getitem__(self, name: str) -> slice:
        """The entries of field ``name`` (a slice into the observation's last axis)."""
        try:
            return self._slices[name]
        except KeyError:
            raise KeyError(
                f"the {self.kind} observation has no field {name!r}; fields: {list(self.fields)}"
            ) from None

    def index(self, name: str) -> int:
        """The entry of a one-entry field (``time``, ``engaged``, ``barrier``)."""
        try:
            return self._index[name]
        except KeyError:
            self[name]  # no such field: a KeyError naming the fields
            f = self.fields[name]
            raise ValueError(f"field {name!r} has {f.size} entries; use layout[{name!r}]") from None

    def view(self, obs: NDArray, name: str) -> NDArray:
        """Field ``name`` of observations ``(..., size)``, shaped ``(..., *field.shape)``."""
        self[name]  # a KeyError naming the fields, if there is no such field
        f = self.fields[name]
        obs = np.asarray(obs)
        if obs.shape[-1] != self.size:
            raise ValueError(
                f"{self.kind} observations have {self.size} entries, got shape {obs.shape}"
            )
        return obs[..., f.slice].reshape(*obs.shape[:-1], *f.shape)

    def as_dict(self, obs: NDArray) -> dict[str, NDArray]:
        """Every field of ``obs`` by name (views, no copies)."""
        return {name: self.view(obs, name) for name in self.fields}

    def table(self) -> str:
        """The layout as a Markdown table: field, entries, shape, meaning."""
        rows = ["| field | entries | shape | meaning |", "|---|---|---|---|"]
        rows += [
            f"| `{f.name}` | {f.start}:{f.stop} | {f.shape} | {f.doc} |"
            for f in self.fields.values()
        ]
        return "\n".join(rows)


def events_per_robot(plan: Plan) -> int:
    """``E``: the most verification events of one robot (rows are padded to it)."""
    return max(len(r.events) for r in plan.robots)


def attacker_layout(plan: Plan, view: str | int = "plan") -> ObservationLayout:
    """The attacker's observation for ``plan`` and the option ``attacker_view``."""
    n, f = len(plan.robots), len(plan.scenario.forbidden)
    T = plan.scenario.horizon
    fields: list[tuple[str, tuple[int, ...], str]] = [
        ("time", (1,), "t / T"),
        ("compromised", (n,), "one-hot of the compromised robot (all zero without attacker)"),
        ("engaged", (1,), "1 once the attacker has driven the robot"),
        ("positions", (n, 2), "every robot's position, plan order"),
        (
            "forbidden_offsets",
            (f, 2),
            "offset from the compromised robot to each region's nearest point",
        ),
    ]
    if view == "plan":
        fields += [
            ("planned", (T + 1, 2), "the compromised robot's planned position at every step"),
            (
                "events",
                (events_per_robot(plan), 4),
                "its verification events (t/T, centre x, centre y, radius), padded with zeros",
            ),
        ]
    else:
        fields.append(
            (
                "upcoming_events",
                (int(view), 4),
                "its next k events (t/T, centre x, centre y, radius), zeros past the last",
            )
        )
    fields.append(
        (
            "deviation",
            (DEVIATION_DIM,),
            "while away for an online task: (1, t_r/T, centre x, "
            "centre y, radius) of its regroup check; zeros otherwise",
        )
    )
    return ObservationLayout("attacker", fields)


def attacker_layout_for(plan: Plan, size: int) -> ObservationLayout:
    """The attacker layout of ``plan`` whose observations have ``size`` entries: the plan
    view, or the view of the next ``k`` events (``attacker_view=k``).
    :meth:`AttackerView.layout_for` of the plan's view."""
    return AttackerView.of(plan).layout_for(size)


#: the attacker views built, one per compiled plan (so one per plan content); an entry goes
#: with its compiled plan
_views: weakref.WeakKeyDictionary[CompiledPlan, AttackerView] = weakref.WeakKeyDictionary()


class AttackerView:
    """The attacker's observations of one plan, decoded: what a policy reads from a batch
    ``(B, D)`` of them, through the named fields of :func:`attacker_layout`.

    One object serves every ``attacker_view`` of the plan: the layout of a batch is found
    from its size (:meth:`layout_for`; the plan view, or the view of the next ``k``
    events). Get it with :meth:`of`: built once per plan (per compiled plan, so two loads of
    one plan file share it), and the env's ``attacker_layout`` is :meth:`layout` of it.
    """

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        #: robots, horizon ``T`` (steps), forbidden regions
        self.n = len(plan.robots)
        self.T = plan.scenario.horizon
        self.n_forbidden = len(plan.scenario.forbidden)
        full = attacker_layout(plan)
        self._by_view: dict[str | int, ObservationLayout] = {"plan": full}
        self._by_size: dict[int, ObservationLayout] = {full.size: full}
        # entries of every view but the plan's own: a view of k events has base + 4 k
        self._base = full.size - full.fields["planned"].size - full.fields["events"].size

    @classmethod
    def of(cls, plan: Plan) -> AttackerView:
        """The attacker view of ``plan``, built on the first call for its compiled plan
        (:func:`secenv.sim.compiled.compile_plan`) and the same object after."""
        compiled = compile_plan(plan)
        view = _views.get(compiled)
        if view is None:
            view = _views[compiled] = cls(compiled.plan)
        return view

    def layout(self, view: str | int = "plan") -> ObservationLayout:
        """The layout of the option ``attacker_view=view`` (``"plan"`` or ``k >= 1``)."""
        out = self._by_view.get(view)
        if out is None:
            if isinstance(view, (str, bool)) or not isinstance(view, (int, np.integer)) or view < 1:
                raise ValueError(f"attacker_view must be 'plan' or a number k >= 1, got {view!r}")
            out = self._by_view[int(view)] = attacker_layout(self.plan, int(view))
            self._by_size.setdefault(out.size, out)
        return out

    def layout_for(self, size: int) -> ObservationLayout:
        """The layout whose observations have ``size`` entries: the plan view, or the view of
        the next ``k`` events; a ``ValueError`` when no view of this plan has that size."""
        out = self._by_size.get(size)
        if out is None:
            k, rest = divmod(size - self._base, 4)
            if rest or k < 1:
                full = self._by_view["plan"]
                raise ValueError(
                    f"no attacker view of this plan has {size} entries (the plan view has "
                    f"{full.size}, a view of k events {self._base} + 4 k)"
                )
            out = self.layout(k)
        return out

    def _of(self, obs: NDArray) -> ObservationLayout:
        out = self._by_size.get(obs.shape[-1])
        return out if out is not None else self.layout_for(obs.shape[-1])

    # --- the fields, decoded (every view has them) -------------------------------------------
    def time(self, obs: NDArray) -> NDArray[np.int64]:
        """The step ``t`` ``(B,)``."""
        return np.rint(obs[:, self._of(obs).index("time")] * self.T).astype(np.int64)

    def engaged(self, obs: NDArray) -> NDArray:
        """1 where the attacker has driven its robot, else 0 ``(B,)``."""
        return obs[:, self._of(obs).index("engaged")]

    def compromised(self, obs: NDArray) -> NDArray[np.int64]:
        """The compromised robot's index in plan order, -1 without attacker ``(B,)``."""
        onehot = obs[:, self._of(obs)["compromised"]]
        return np.where(onehot.max(axis=1) > 0.5, onehot.argmax(axis=1), -1)

    def positions(self, obs: NDArray) -> NDArray[np.float64]:
        """Every robot's position ``(B, N, 2)``, plan order."""
        return self._of(obs).view(obs, "positions").astype(np.float64)

    def position(self, obs: NDArray, robot: NDArray[np.int64]) -> NDArray[np.float64]:
        """The position of robot ``robot[b]`` in entry ``b`` ``(B, 2)`` (robot 0 where -1)."""
        pos = self._of(obs).view(obs, "positions")
        return pos[np.arange(len(obs)), np.maximum(robot, 0)].astype(np.float64)

    def forbidden_offsets(self, obs: NDArray) -> NDArray[np.float64]:
        """Offsets from the compromised robot to each region's nearest point ``(B, F, 2)``."""
        return self._of(obs).view(obs, "forbidden_offsets").astype(np.float64)

    def deviation(
        self, obs: NDArray
    ) -> tuple[NDArray[np.bool_], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """The deviation block: away for an online task ``(B,)``, regroup step ``(B,)``, its
        check's disk centre ``(B, 2)`` and radius ``(B,)``."""
        dev = self._of(obs).view(obs, "deviation").astype(np.float64)
        t_r = np.rint(dev[:, 1] * self.T).astype(np.int64)
        return dev[:, 0] > 0.5, t_r, dev[:, 2:4], dev[:, 4]

    def events(self, obs: NDArray) -> NDArray[np.float64]:
        """The event rows the view shows, ``(t/T, centre x, centre y, radius)`` ``(B, K, 4)``:
        all the robot's events (plan view, ``K = E``) or its next ``k`` (``K = k``); zero
        rows for padding."""
        lay = self._of(obs)
        name = "upcoming_events" if "upcoming_events" in lay else "events"
        return lay.view(obs, name).astype(np.float64)

    def planned(self, obs: NDArray) -> NDArray[np.float64]:
        """The compromised robot's planned positions ``(B, T+1, 2)`` (the plan view only)."""
        lay = self._of(obs)
        if "planned" not in lay:
            raise ValueError(
                "the planned positions are in the plan view only (attacker_view='plan'); "
                f"these observations have {lay.size} entries, a view of the next events"
            )
        return lay.view(obs, "planned").astype(np.float64)


def robot_layout(plan: Plan, max_tasks: int = 4) -> ObservationLayout:
    """A robot's observation for ``plan`` and the option ``max_tasks``."""
    n = len(plan.robots)
    return ObservationLayout(
        "robot",
        [
            ("time", (1,), "t / T"),
            ("position", (2,), "own position"),
            ("planned", (2,), "own planned position now"),
            ("next_event_steps", (1,), "steps to the next verification event / T"),
            ("next_event_position", (2,), "its planned position there"),
            ("barrier", (1,), "deadline barrier h / (v_max dt T)"),
            ("positions", (n, 2), "every robot's position, plan order"),
            ("tasks", (max_tasks, 3), "active online tasks (x, y, active), nearest first"),
        ],
    )


def state_layout(plan: Plan, max_tasks: int = 4) -> ObservationLayout:
    """The global state (``env.state()``): what a centralized critic needs, for every robot."""
    n = len(plan.robots)
    return ObservationLayout(
        "state",
        [
            ("time", (1,), "t / T"),
            ("positions", (n, 2), "every robot's position, plan order"),
            ("planned", (n, 2), "every robot's planned position now"),
            (
                "next_event",
                (n, 3),
                "each robot's next check: (steps to it / T, its planned "
                "point x, y); a deviating robot's is its regroup; zeros after its last",
            ),
            (
                "away",
                (n, 2),
                "(1, regroup step / T) for a robot away for an online task, else zeros",
            ),
            ("compromised", (n,), "one-hot of the compromised robot (all zero without)"),
            ("engaged", (1,), "1 once the attacker has driven its robot"),
            ("tasks", (max_tasks, 3), "the first active online tasks (x, y, 1), zeros if fewer"),
        ],
    )

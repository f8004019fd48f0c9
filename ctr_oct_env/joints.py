"""Actuated joint sets: which of the 2n joints (α1, ρ1, ..., αn, ρn) a task moves, and how well.

A joint set names its actuated *inputs*, per tube: single joints (``"alpha1"`` ... ``"rho4"``)
or a coupled translation of two neighbours (``"rho23"``: the paper's ρ2 = ρ3 moved together,
Baran et al. Sec. IV; ``"rho12"``, ``"rho34"``). Every joint not in the set stays at home.
:class:`JointSet` maps an input vector u (k,) (rad, m) to the joints q (2n,) of an n-tube robot
(1 to 4 tubes; :func:`inputs_of` lists an n-tube robot's inputs) and back, owns the action
scaling (:meth:`JointSet.command`: an action in [-1, 1]^k times the per-input increment
``scale``, added to the last command), and :func:`tip_jacobian` estimates the 3 × k tip Jacobian
in the B-scan frame by central differences of the kinematics (µm per rad, µm per m).

The paper's 2-D task is the set :data:`PAPER_INPUTS` = (α3, ρ2 = ρ3) (on n tubes
:func:`paper_inputs`: the innermost rotation and the two innermost translations; on a robot
:func:`paper_joint_set`, its map (α3, ρ) ↔ q) with fixed increments (``step``, rad and m);
the 3-D task's sets are scaled from the home Jacobian instead (every input moves the tip the
same distance at |a| = 1, see ``ctr_oct_env.envs.base3d.action_scale``).

The conditioning of a set (:func:`conditioning`) is computed on the *column-normalised*
Jacobian: each column divided by its norm, so the figure does not depend on the units or the
action scaling of the joints (those only stretch columns) and says how independent the tip
directions of the inputs are; 1 is three orthogonal directions, ∞ a direction the set cannot
move the tip in. The column norms (tip speed per unit input) set the action scaling instead.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from itertools import combinations
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from ctr_oct_env.config import StrictModel

if TYPE_CHECKING:
    from ctr_oct_env.kinematics import RobotConfig

__all__ = [
    "INPUTS",
    "MAX_TUBES",
    "PAPER_INPUTS",
    "InputName",
    "JointSet",
    "JointSetConfig",
    "candidate_sets",
    "conditioning",
    "inputs_of",
    "paper_inputs",
    "paper_joint_set",
    "tip_jacobian",
    "volume_inputs",
]

MAX_TUBES = 4  # robots of 1 to 4 tubes (RobotConfig); inputs are named per tube
InputName = Literal["alpha1", "rho1", "alpha2", "rho2", "alpha3", "rho3", "alpha4", "rho4",
                    "rho12", "rho23", "rho34"]  # fmt: skip


def _columns(name: str) -> tuple[int, ...]:
    """Which entries of q = [α1, ρ1, α2, ρ2, ...] an input moves (with weight 1): ``alpha<i>``
    and ``rho<i>`` tube i's, ``rho<i><i+1>`` both translations of a pair moved together."""
    digits = [int(c) for c in name.removeprefix("alpha").removeprefix("rho")]
    if name.startswith("alpha"):
        return (2 * digits[0] - 2,)
    return tuple(2 * d - 1 for d in digits)


def inputs_of(n_tubes: int) -> tuple[str, ...]:
    """The inputs of an n-tube robot: every single joint and the paper's coupled translation of
    the two innermost tubes (``rho23`` for three tubes)."""
    singles = tuple(f"{j}{i}" for i in range(1, n_tubes + 1) for j in ("alpha", "rho"))
    return singles + ((f"rho{n_tubes - 1}{n_tubes}",) if n_tubes >= 2 else ())


def paper_inputs(n_tubes: int) -> tuple[str, str]:
    """The paper's 2-D task on an n-tube robot: the innermost rotation and the two innermost
    translations moved together (Baran et al. Sec. IV: α3, ρ2 = ρ3 on three tubes)."""
    if not 2 <= n_tubes <= MAX_TUBES:
        raise ValueError(f"the paper's task moves the two innermost tubes: it needs 2 to "
                         f"{MAX_TUBES} tubes, got {n_tubes}")  # fmt: skip
    return (f"alpha{n_tubes}", f"rho{n_tubes - 1}{n_tubes}")


def volume_inputs(n_tubes: int) -> tuple[str, str, str]:
    """The volume task's default inputs on an n-tube robot: the outer rotation and the two
    innermost translations (α1, ρ2, ρ3 on three tubes: ``ctr-oct bench jointsets``'s choice for
    the prototype; on 2 and 4 tubes the same pattern, not a study of those robots)."""
    if not 2 <= n_tubes <= MAX_TUBES:
        raise ValueError(f"a volume's task needs three inputs: 2 to {MAX_TUBES} tubes, got "
                         f"{n_tubes}")  # fmt: skip
    return ("alpha1", f"rho{n_tubes - 1}", f"rho{n_tubes}")


INPUTS: tuple[str, ...] = inputs_of(3)  # the prototype's (Table I: three tubes)
PAPER_INPUTS: tuple[str, ...] = paper_inputs(3)  # Baran et al. Sec. IV: α3, ρ2 = ρ3
# An input is read back (JointSet.u) from the last joint it moves (ρ23: ρ3, the innermost stage).
_COLUMNS: dict[str, tuple[int, ...]] = {n: _columns(n) for n in InputName.__args__}
# Central-difference steps: small against the field, large against the solver tolerance.
FD_STEP = {"rad": 1e-3, "m": 10e-6}
# Largest action increment an input may be given (a step beyond them outruns the tracker's search
# window by far; they were the 2-D config's bounds before the joint set owned the scaling).
MAX_STEP = {"rad": 0.5, "m": 2e-3}
_SYMBOLS = {n: ("ρ" if len(c) == 2 else n.replace("alpha", "α").replace("rho", "ρ"))
            for n, c in _COLUMNS.items()}  # a coupled pair is written ρ (ρ2 = ρ3)  # fmt: skip


def is_rotary(name: str) -> bool:
    """An angle (rad) rather than a translation (m)."""
    return name.startswith("alpha")


class JointSetConfig(StrictModel):
    """The actuated inputs of a task (see the module doc) and, optionally, their action scaling.

    The default inputs are the 3-D task's, chosen by ``ctr-oct bench jointsets`` (docs/3d.md):
    the best-conditioned set over the workspace. ``step`` gives each input's increment at
    |a| = 1 (rad or m); None leaves the scaling to the env (the 3-D ids scale from the home
    Jacobian, ``max_step_um``).
    """

    inputs: tuple[InputName, ...] = Field(
        volume_inputs(3), min_length=1, max_length=2 * MAX_TUBES,
        description="actuated inputs, each moving its joints from home (rad or m)",
    )
    step: tuple[float, ...] | None = Field(
        None, description="increment of each input at |a| = 1 (rad or m); None: set by the env"
    )

    @field_validator("inputs")
    @classmethod
    def _disjoint(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        used: list[int] = []
        for name in v:
            cols = _COLUMNS[name]
            if set(cols) & set(used):
                raise ValueError(
                    f"input {name!r} moves a joint another input of {v} already moves; "
                    "each joint belongs to one input at most"
                )
            used += cols
        return v

    @model_validator(mode="after")
    def _steps(self) -> JointSetConfig:
        if self.step is None:
            return self
        if len(self.step) != len(self.inputs):
            raise ValueError(
                f"step has {len(self.step)} values for the {len(self.inputs)} inputs "
                f"{list(self.inputs)}; give one increment per input"
            )
        for name, value in zip(self.inputs, self.step, strict=True):
            unit = "rad" if is_rotary(name) else "m"
            if not 0.0 < value <= MAX_STEP[unit]:
                raise ValueError(
                    f"step of {name} is {value} {unit}; allowed: 0 < step <= "
                    f"{MAX_STEP[unit]} {unit}"
                )
        return self


class JointSet:
    """u (k,) ↔ q (2n,) for one :class:`JointSetConfig` around a home q (rad, m), and the action
    scaling: ``scale`` (k,) is each input's increment at |a| = 1 (rad or m), from the argument,
    else the config's ``step`` (None: :meth:`command` is not available)."""

    def __init__(self, config: JointSetConfig | None = None, q_home: np.ndarray | None = None,
                 scale: np.ndarray | None = None):
        self.config = config or JointSetConfig()
        self.inputs = self.config.inputs
        step = scale if scale is not None else self.config.step
        self.scale = None if step is None else np.asarray(step, dtype=np.float64)
        self.q_home = np.zeros(6) if q_home is None else np.asarray(q_home, dtype=np.float64)
        size = self.q_home.shape[0] if self.q_home.ndim == 1 else 0
        if not (size % 2 == 0 and 2 <= size <= 2 * MAX_TUBES):
            raise ValueError(f"q_home must have shape (2n,) for n = 1 to {MAX_TUBES} tubes, got "
                             f"{self.q_home.shape}")  # fmt: skip
        beyond = [n for n in self.inputs if max(_COLUMNS[n]) >= size]
        if beyond:
            raise ValueError(f"inputs {beyond} move tubes this {size // 2}-tube robot does not "
                             f"have; its inputs are {list(inputs_of(size // 2))}")  # fmt: skip
        self.matrix = np.zeros((size, len(self.inputs)))  # q = q_home + matrix @ u
        for j, name in enumerate(self.inputs):
            self.matrix[list(_COLUMNS[name]), j] = 1.0
        self.rotary = np.array([is_rotary(n) for n in self.inputs])

    @property
    def k(self) -> int:
        return len(self.inputs)

    @property
    def symbols(self) -> tuple[str, ...]:
        """The inputs as the docs write them: α1 ... ρ4, ρ for a coupled pair (ρ2 = ρ3)."""
        return tuple(_SYMBOLS[n] for n in self.inputs)

    def scaled(self, scale: np.ndarray) -> JointSet:
        """The same set with the action scaling ``scale`` (k,) (rad or m)."""
        return JointSet(self.config, self.q_home, scale)

    def command(self, u_last: np.ndarray, action: object) -> np.ndarray:
        """Commanded inputs (k,): ``u_last + clip(action, -1, 1) · scale`` (rad, m).

        Raises ValueError for anything but k finite numbers; out-of-Box actions are clipped
        (the documented Gymnasium convention).
        """
        if self.scale is None:
            raise RuntimeError("this JointSet has no action scaling (config.step or scale)")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (self.k,) or not np.all(np.isfinite(a)):
            raise ValueError(
                f"action must be {self.k} finite numbers (Δ{', Δ'.join(self.symbols)}), each "
                f"scaled from [-1, 1] (values outside are clipped to it), got "
                f"{np.asarray(action)!r}"
            )
        return u_last + np.clip(a, -1.0, 1.0) * self.scale

    def q(self, u: np.ndarray) -> np.ndarray:
        """Joints (2n,) of inputs u (k,) (rad, m); joints outside the set at home."""
        return self.q_home + self.matrix @ np.asarray(u, dtype=np.float64)

    def u(self, q: np.ndarray) -> np.ndarray:
        """Inputs (k,) of joints q (2n,): the last joint each input moves, minus home."""
        arr = np.asarray(q, dtype=np.float64) - self.q_home
        return np.array([arr[_COLUMNS[n][-1]] for n in self.inputs])

    def fd_steps(self) -> np.ndarray:
        """Central-difference step of each input (rad or m)."""
        return np.where(self.rotary, FD_STEP["rad"], FD_STEP["m"])


def paper_joint_set(robot: RobotConfig | int) -> JointSet:
    """The paper's task inputs (:func:`paper_inputs`: α3, ρ2 = ρ3 on three tubes) on a robot, or
    on an n-tube robot (an int) at its home (every joint 0): ``.q([α rad, ρ m])`` gives the joints
    (2n,), ``.u(q)`` the inputs back; no action scaling (the env's is ``EnvConfig.joints``)."""
    n_tubes = robot if isinstance(robot, int) else robot.n_tubes
    q_home = np.zeros(2 * n_tubes) if isinstance(robot, int) else robot.q_home
    return JointSet(JointSetConfig(inputs=paper_inputs(n_tubes)), q_home)


def tip_jacobian(tip_um: Callable[[np.ndarray], np.ndarray], joints: JointSet,
                 u: np.ndarray) -> np.ndarray:
    """3 × k Jacobian d tip / d u by central differences; ``tip_um(q)`` gives the tip (3,) µm.

    Columns are µm per rad (angles) and µm per m (translations).
    """
    u = np.asarray(u, dtype=np.float64)
    steps = joints.fd_steps()
    jac = np.empty((3, joints.k))
    for j in range(joints.k):
        du = np.zeros(joints.k)
        du[j] = steps[j]
        jac[:, j] = (tip_um(joints.q(u + du)) - tip_um(joints.q(u - du))) / (2.0 * steps[j])
    return jac


def conditioning(jac: np.ndarray) -> float:
    """Condition number σ_max / σ_min of the column-normalised Jacobian (∞ if rank-deficient)."""
    norms = np.linalg.norm(jac, axis=0)
    if np.any(norms == 0.0):
        return float("inf")
    s = np.linalg.svd(jac / norms, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0.0 else float("inf")


def candidate_sets(size: int = 3, names: Iterable[str] | None = None, n_tubes: int = 3
                   ) -> list[tuple[str, ...]]:
    """Every set of ``size`` inputs (of ``names``, default an ``n_tubes`` robot's) that moves each
    joint at most once."""
    out = []
    for combo in combinations(tuple(inputs_of(n_tubes) if names is None else names), size):
        cols = [c for n in combo for c in _COLUMNS[n]]
        if len(cols) == len(set(cols)):
            out.append(combo)
    return out

"""A controller written once as a compiled law: the contract, the helpers a law calls, and its readable runner.

A :class:`ControlLaw` is a class with typed parameters (a pydantic model, ``[controller.parameters]`` in a
scenario) and two plain functions in the numeric subset numba compiles (numpy arrays, ``math``, loops):

* ``voltages(gains, t, view, reference, state, out)`` writes the armature voltages u (n, V) into ``out``;
* ``update(gains, t, period, view, reference, state, voltages, applied, limited, next_state)`` writes the
  controller's state one control period later into ``next_state`` (zero-order hold: the measurements and
  the voltages held over the period);
* optionally ``rate(gains, t, view, reference, state, voltages, applied, limited, out)``, the state's time
  derivative into ``out``: what continuous-time control (``simulation.control_mode = "continuous"``, readable
  path) integrates beside the plant's state. Without it a law with states runs sampled-data only.

edrm compiles the closed loop with these two functions in it (``edrm.simulation``); the readable simulator
calls the very same functions uncompiled (:class:`LawController`). Both hand them the same arguments:

* ``gains``: what :meth:`ControlLaw.gains` packed from the parameters (a tuple of floats and float arrays);
* ``view``: a :class:`NominalView`, the controller's nominal model evaluated at the measured joint state;
* ``reference``: a :class:`ReferenceView`, the path and the reference model's output (eq. 16) at time t;
* ``state``, ``next_state``: float arrays of :meth:`ControlLaw.state_size` entries (possibly empty);
* ``voltages``: the voltages the law asked for this sample, ``applied``: what the drive applied after the
  voltage and current limits, ``limited``: whether they differ (for anti-windup).

The helpers below (:func:`inverse_dynamics_voltages`, :func:`torque_voltages`, :func:`solve_jacobian`) are the
nominal model's maps a law needs most; they run uncompiled on the readable path and are called from the compiled
loop (not inlined: numba 0.68's inlining of these helpers miscompiled the LU solve). A law that allocates nothing
(it writes into the arrays it is given) runs in a loop compiled without reference counting, several times faster
per sample than one that allocates (``edrm.simulation._law_core.needs_refcounting``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

import numpy as np
from numba.extending import register_jitable
from pydantic import BaseModel, ConfigDict

from edrm.control._base import ControlEvaluation, Controller, ReferenceSample
from edrm.errors import ConfigError

if TYPE_CHECKING:
    from edrm.control._search_space import SearchSpace
    from edrm.models import ElectricallyDrivenArm


class NominalView(NamedTuple):
    """The controller's nominal model at the measured joint state: what a law reads.

    Every array is the law's to read, never to write. Shapes: n joints, m task coordinates (m = n).

    Attributes
    ----------
    q, qd : numpy.ndarray, shape (n,)
        The measured joint angles (rad) and speeds (rad/s), after any sensor model.
    h, velocity : numpy.ndarray, shape (m,)
        ``h = phi(q)`` (m, and rad for a pose task's orientation) and ``h' = J q'`` (eq. 6-7).
    jacobian : numpy.ndarray, shape (m, n)
        ``J(q)`` of the nominal kinematics.
    jacobian_dot_qd : numpy.ndarray, shape (m,)
        ``J'(q, q') q'``, m/s^2.
    inertia : numpy.ndarray, shape (n, n)
        The nominal arm's joint-space inertia ``D(q)`` (link side, without the rotors), kg m^2.
    bias : numpy.ndarray, shape (n,)
        ``C(q, q') q' + g(q)`` plus the nominal friction and load torques, N m (link side).
    rotor_inertia : numpy.ndarray, shape (n,)
        ``Jm / r^2`` per joint, kg m^2 (the rotors seen at the joints).
    torque_gain : numpy.ndarray, shape (n,)
        ``R r / Km``: volts per N m of joint torque (quasi-static motor, eq. 2-5), V/(N m).
    speed_gain : numpy.ndarray, shape (n,)
        ``(R B / Km + Kb) / r``: volts per rad/s of joint speed (motor damping and back EMF), V s/rad.
    lu, pivots : numpy.ndarray, shapes (m, n) and (m,)
        ``J``'s LU factors with partial pivoting (:func:`lu_factor`), for :func:`solve_jacobian`.
    """

    q: np.ndarray
    qd: np.ndarray
    h: np.ndarray
    velocity: np.ndarray
    jacobian: np.ndarray
    jacobian_dot_qd: np.ndarray
    inertia: np.ndarray
    bias: np.ndarray
    rotor_inertia: np.ndarray
    torque_gain: np.ndarray
    speed_gain: np.ndarray
    lu: np.ndarray
    pivots: np.ndarray


class ReferenceView(NamedTuple):
    """What the law tracks at time t, each of shape (m,).

    Attributes
    ----------
    path : numpy.ndarray
        The desired path ``Vd(t)`` (eq. 40 for the paper's circle), m.
    position, velocity : numpy.ndarray
        The reference model's output ``hd`` and ``hd'`` (eq. 16), m and m/s.
    acceleration : numpy.ndarray
        ``hd'' = a0 (Vd - hd) - a1 hd'`` (eq. 16), m/s^2.
    """

    path: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


# -- the numeric helpers a law calls (plain Python on the readable path, inlined in the compiled loop) ---------


@register_jitable(error_model="numpy")
def lu_factor(matrix, pivots):  # type: ignore[no-untyped-def]
    """Gaussian elimination with partial pivoting of ``matrix`` (m, m) in place; returns ``|det matrix|``.

    Leaves U in the upper triangle, the multipliers below it and the pivot row of each column in ``pivots``
    (m floats) for :func:`lu_solve_factored`. Returns 0 at the first zero pivot, where it stops.
    """
    n = matrix.shape[0]
    det = 1.0
    for col in range(n):
        pivot = col
        for row in range(col + 1, n):
            if abs(matrix[row, col]) > abs(matrix[pivot, col]):
                pivot = row
        pivots[col] = pivot
        if matrix[pivot, col] == 0.0:
            det = 0.0
            break
        if pivot != col:
            for k in range(col, n):
                matrix[col, k], matrix[pivot, k] = matrix[pivot, k], matrix[col, k]
        det *= matrix[col, col]
        for row in range(col + 1, n):
            factor = matrix[row, col] / matrix[col, col]
            matrix[row, col] = factor
            for k in range(col + 1, n):
                matrix[row, k] -= factor * matrix[col, k]
    return abs(det)


@register_jitable(error_model="numpy")
def lu_solve_factored(matrix, pivots, rhs, out):  # type: ignore[no-untyped-def]
    """``out = A^-1 rhs`` from :func:`lu_factor`'s ``matrix`` and ``pivots`` (``rhs`` overwritten).

    Gaussian elimination of the right-hand side with the factorisation's row swaps and multipliers, then back
    substitution: for a non-singular A the operations of one elimination of ``[A | rhs]``.
    """
    n = rhs.size
    for col in range(n):
        pivot = int(pivots[col])
        if pivot != col:
            rhs[col], rhs[pivot] = rhs[pivot], rhs[col]
        for row in range(col + 1, n):
            rhs[row] -= matrix[row, col] * rhs[col]
    for i in range(n - 1, -1, -1):
        s = rhs[i]
        for k in range(i + 1, n):
            s -= matrix[i, k] * out[k]
        out[i] = s / matrix[i, i]


@register_jitable(error_model="numpy")
def solve_jacobian(view, rhs, out):  # type: ignore[no-untyped-def]
    """``out = J^-1 rhs`` (n) from the view's LU factors; ``rhs`` (m) is overwritten."""
    lu_solve_factored(view.lu, view.pivots, rhs, out)


@register_jitable(error_model="numpy")
def inverse_dynamics_voltages(view, task_acceleration, joint_acceleration, out):  # type: ignore[no-untyped-def]
    """The nominal inner loop (eq. 11): voltages ``out`` (n, V) that give ``h'' = task_acceleration`` (m, m/s^2).

    ``q'' = J^-1 (v' - J' q')`` into ``joint_acceleration`` (n, rad/s^2), then ``u = Dbar_hat q'' + Cbar_hat``
    (eq. 5): ``R r / Km ((D + Jm / r^2) q'' + bias) + (R B / Km + Kb) / r q'`` per joint. ``out`` is also used
    as the solve's right-hand side, so it must not be ``task_acceleration``.
    """
    m = task_acceleration.size
    for i in range(m):
        out[i] = task_acceleration[i] - view.jacobian_dot_qd[i]
    lu_solve_factored(view.lu, view.pivots, out, joint_acceleration)
    n = view.qd.size
    for j in range(n):
        total = view.bias[j] + view.rotor_inertia[j] * joint_acceleration[j]
        for i in range(n):
            total += view.inertia[j, i] * joint_acceleration[i]
        out[j] = view.torque_gain[j] * total + view.speed_gain[j] * view.qd[j]


@register_jitable(error_model="numpy")
def torque_voltages(view, torque, out):  # type: ignore[no-untyped-def]
    """Voltages ``out`` (n, V) for the joint torques ``torque + bias`` with the motors quasi-static (eq. 2-5).

    ``u = R r / Km (torque + bias) + (R B / Km + Kb) / r q'``: ``torque`` (n, N m) on top of the nominal
    bias (gravity, Coriolis, friction and load), the motors' damping and back EMF compensated; the rotors'
    inertia is left out (it needs q'').
    """
    n = view.qd.size
    for j in range(n):
        out[j] = view.torque_gain[j] * (torque[j] + view.bias[j]) + view.speed_gain[j] * view.qd[j]


@register_jitable(error_model="numpy")
def keep_state(gains, t, period, view, reference, state, voltages, applied, limited, next_state):  # type: ignore[no-untyped-def]
    """The update of a law without states (or whose states hold): ``next_state = state``."""
    for i in range(state.size):
        next_state[i] = state[i]


# -- the contract ---------------------------------------------------------------------------------------------


class NoParameters(BaseModel):
    """A law without parameters: ``[controller.parameters]`` must be empty."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class ControlLaw:
    """Base class of a controller written as a law; subclass it and name it in ``controller.kind``.

    Class attributes and methods a subclass sets (all optional but ``voltages``):

    * ``Parameters``: a pydantic model (``extra="forbid"`` is added when missing) of the parameters, read from
      ``[controller.parameters]``; give each field its unit in its description.
    * :meth:`state_size`, :meth:`initial_state`: the controller's own states (default none).
    * :meth:`gains`: the parameters packed for the law (default: the fields in order, numbers as floats and
      lists as float arrays).
    * ``voltages`` and ``update``: the law, as static methods (see the module's docstring for the arguments);
      ``rate``: the state's derivative for continuous-time control (optional; None: sampled-data only).
    * :meth:`search_space`: what ``edrm tune`` may change (default: nothing).
    * ``colour``: its colour in comparison figures.

    The class itself is never instantiated by edrm; everything it declares is read from the class, so a
    worker process only needs to import its module.
    """

    Parameters: ClassVar[type[BaseModel]] = NoParameters
    colour: ClassVar[str] = "tab:olive"

    @classmethod
    def state_size(cls, parameters: Any, m: int, n: int) -> int:
        """The number of controller states for m task coordinates and n joints (default 0)."""
        return 0

    @classmethod
    def initial_state(cls, parameters: Any, m: int, n: int) -> np.ndarray:
        """The state at t = 0, shape (state_size,): zeros by default."""
        return np.zeros(cls.state_size(parameters, m, n))

    @classmethod
    def gains(cls, parameters: Any, m: int, n: int, period: float) -> tuple:
        """The parameters as the law reads them: ``tuple(field values)``, lists as float arrays.

        ``period`` is the control period (s), for a law that discretises a filter once per run.
        """
        packed: list[Any] = []
        for name in type(parameters).model_fields:
            value = getattr(parameters, name)
            if isinstance(value, bool):
                packed.append(float(value))
            elif isinstance(value, int | float):
                packed.append(float(value))
            else:
                packed.append(np.ascontiguousarray(np.asarray(value, dtype=float)))
        return tuple(packed)

    @classmethod
    def search_space(cls, kind: str) -> SearchSpace:
        """What ``edrm tune`` may change, keys ``controller.parameters.NAME``; default: nothing."""
        from edrm.control._search_space import SearchSpace

        return SearchSpace(kind, ())

    @staticmethod
    def voltages(gains, t, view, reference, state, out):  # type: ignore[no-untyped-def]
        """Write the voltages (n, V) into ``out``."""
        raise NotImplementedError

    update = staticmethod(keep_state)
    #: ``rate(gains, t, view, reference, state, voltages, applied, limited, out)`` (a static method) or None
    rate: ClassVar[Any] = None


def law_parameters(law: type[ControlLaw], values: dict[str, Any], kind: str) -> Any:
    """``law.Parameters`` validated from ``[controller.parameters]``; a ConfigError names the key and the value."""
    from pydantic import ValidationError

    model = law.Parameters
    try:
        if model.model_config.get("extra") != "forbid":
            unknown = sorted(set(values) - set(model.model_fields))
            if unknown:
                allowed = ", ".join(model.model_fields) or "none"
                raise ConfigError(
                    f"controller.parameters.{unknown[0]}: unknown key for controller {kind!r}; allowed: {allowed}"
                )
        return model.model_validate(values)
    except ValidationError as error:
        first = error.errors()[0]
        location = ".".join(str(part) for part in first["loc"])
        allowed = ", ".join(model.model_fields) or "none"
        if first["type"] == "extra_forbidden":
            raise ConfigError(
                f"controller.parameters.{location}: unknown key for controller {kind!r}; allowed: {allowed}"
            ) from None
        raise ConfigError(
            f"controller.parameters.{location}: {first.get('input')!r} is not allowed; {first['msg']}"
        ) from None


def nominal_view(model: ElectricallyDrivenArm, t: float, q: np.ndarray, qd: np.ndarray) -> NominalView:
    """The :class:`NominalView` of ``model`` at the measured ``q`` (rad), ``q'`` (rad/s) and time ``t`` (s).

    What the compiled loop hands a law, computed with the readable model (same quantities, round-off apart).
    """
    arm = model.arm
    jacobian = np.ascontiguousarray(arm.jacobian(q), dtype=float)
    lu = jacobian.copy()
    pivots = np.zeros(jacobian.shape[0])
    lu_factor(lu, pivots)
    return NominalView(
        q=np.asarray(q, dtype=float), qd=np.asarray(qd, dtype=float),
        h=np.asarray(arm.forward_kinematics(q), dtype=float), velocity=jacobian @ qd, jacobian=jacobian,
        jacobian_dot_qd=np.asarray(arm.jacobian_dot_times_qd(q, qd), dtype=float),
        inertia=np.asarray(arm.mass_matrix(q), dtype=float),
        bias=np.asarray(model.joint_bias_torque(t, q, qd), dtype=float),
        rotor_inertia=np.asarray(model.Jm / model.r**2, dtype=float), torque_gain=np.asarray(model._input_gain),
        speed_gain=np.asarray(model._velocity_gain), lu=lu, pivots=pivots,
    )  # fmt: skip


def reference_view(reference: ReferenceSample) -> ReferenceView:
    """The :class:`ReferenceView` of the readable simulator's reference sample."""
    acceleration = reference.acceleration
    if acceleration is None:
        raise ConfigError("reference.acceleration: None is not allowed; a ControlLaw reads hd''")
    return ReferenceView(reference.path, reference.position, reference.velocity, acceleration)


class _LawContext(NamedTuple):
    """What an evaluation keeps for the law's update and rate: the time, the view, the reference and the state."""

    t: float
    view: NominalView
    reference: ReferenceView
    state: np.ndarray


@dataclass(frozen=True, kw_only=True, eq=False)
class LawController(Controller):
    """A :class:`ControlLaw` on the readable simulator: the law's own functions, not compiled.

    Parameters
    ----------
    law : type[ControlLaw]
        The law's class.
    kind : str
        Its name in ``controller.kind`` (``"package.module:ClassName"`` or an entry point's name).
    parameters : pydantic model
        ``law.Parameters`` validated from ``[controller.parameters]``.
    model : ElectricallyDrivenArm
        The controller's nominal model.
    period : float
        The control period, s (what :meth:`ControlLaw.gains` and ``update`` get).
    """

    law: type[ControlLaw]
    kind: str
    parameters: Any
    model: ElectricallyDrivenArm
    period: float
    _gains: tuple = field(default=(), repr=False)
    _size: int = field(default=0, repr=False)

    def __post_init__(self) -> None:
        m, n = self.model.arm.n_task, self.model.n_joints
        object.__setattr__(self, "_gains", self.law.gains(self.parameters, m, n, self.period))
        size = int(self.law.state_size(self.parameters, m, n))
        if size < 0:
            raise ConfigError(f"{self.kind}.state_size: {size} is not allowed; a count >= 0 is required")
        object.__setattr__(self, "_size", size)

    @property
    def gains(self) -> tuple:
        """What the law reads as ``gains``."""
        return self._gains

    @property
    def n_states(self) -> int:
        return self._size

    def initial_state(self) -> np.ndarray:
        m, n = self.model.arm.n_task, self.model.n_joints
        state = np.ascontiguousarray(self.law.initial_state(self.parameters, m, n), dtype=float)
        if state.shape != (self._size,):
            raise ConfigError(
                f"{self.kind}.initial_state: shape {state.shape} is not allowed; ({self._size},) (state_size) "
                "is required"
            )
        return state

    @property
    def anti_windup_active(self) -> bool:
        return self._size > 0  # the law's update sees `limited` and decides itself

    def evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: ReferenceSample, state: np.ndarray
    ) -> ControlEvaluation:
        view = nominal_view(self.model, t, q, qd)
        target = reference_view(reference)
        out = np.zeros(self.model.n_joints)
        voltage_law = _plain(self.law.voltages)
        voltage_law(self._gains, float(t), view, target, state, out)
        context = _LawContext(float(t), view, target, state)
        return ControlEvaluation(
            voltages=out, state_derivative=self._rate(context, out, out, False), task_error=view.h - target.position,
            inner=context,  # type: ignore[arg-type]
        )  # fmt: skip

    def _rate(self, context: _LawContext, voltages: np.ndarray, applied: np.ndarray, limited: bool) -> np.ndarray:
        """The law's ``rate`` at the evaluation's inputs (zeros without one: sampled-data control only)."""
        rate = np.zeros(self._size)
        if self._size and self.law.rate is not None:
            _plain(self.law.rate)(
                self._gains, context.t, context.view, context.reference, context.state, voltages, applied,
                bool(limited), rate,
            )  # fmt: skip
        return rate

    def limited_state_rate(self, evaluation: ControlEvaluation, applied: np.ndarray) -> np.ndarray:
        """The law's ``rate`` when the drive applied ``applied`` (continuous-time control at a limit)."""
        context: _LawContext = evaluation.inner  # type: ignore[assignment]
        return self._rate(context, evaluation.voltages, applied, True)

    def require_control_mode(self, mode: str) -> None:
        """Refuse continuous-time control for a law with states and no ``rate``: its update is sampled-data."""
        if mode == "sampled" or self._size == 0 or self.law.rate is not None:
            return
        raise ConfigError(
            f"simulation.control_mode: 'continuous' is not allowed with controller {self.kind!r}: a ControlLaw with "
            "states and no rate is a sampled-data controller (its update is over one period); use 'sampled', or "
            "give the law a rate"
        )

    def _next_state(self, state: np.ndarray, evaluation: ControlEvaluation, period: float, applied: np.ndarray,
                    limited: bool) -> np.ndarray:  # fmt: skip
        context: _LawContext = evaluation.inner  # type: ignore[assignment]
        next_state = np.zeros(self._size)
        _plain(self.law.update)(
            self._gains, context.t, float(period), context.view, context.reference, state, evaluation.voltages,
            applied, bool(limited), next_state,
        )  # fmt: skip
        return next_state

    def sampled_update(self, state: np.ndarray, evaluation: ControlEvaluation, period: float) -> np.ndarray:
        if self._size == 0:
            return state
        return self._next_state(state, evaluation, period, evaluation.voltages, False)

    def limited_update(
        self, state: np.ndarray, evaluation: ControlEvaluation, period: float, applied: np.ndarray
    ) -> np.ndarray:
        if self._size == 0:
            return state
        return self._next_state(state, evaluation, period, applied, True)


def _plain(function: Any) -> Any:
    """The Python function behind ``function`` (a numba dispatcher's ``py_func``), to run it uncompiled."""
    return getattr(function, "py_func", function)


def law_identity(law: type[ControlLaw]) -> str:
    """``module:qualname`` and a hash of the law's module source: what a compiled loop of it is cached under."""
    import hashlib
    import inspect
    import sys

    module = sys.modules.get(law.__module__)
    try:
        source = inspect.getsource(module) if module is not None else ""
    except (OSError, TypeError):
        source = ""
    digest = hashlib.sha256(source.encode()).hexdigest()[:16]
    return f"{law.__module__}:{law.__qualname__}:{digest}"


__all__ = [
    "ControlLaw",
    "LawController",
    "NoParameters",
    "NominalView",
    "ReferenceView",
    "inverse_dynamics_voltages",
    "keep_state",
    "law_identity",
    "law_parameters",
    "lu_factor",
    "lu_solve_factored",
    "nominal_view",
    "reference_view",
    "solve_jacobian",
    "torque_voltages",
]  # fmt: skip

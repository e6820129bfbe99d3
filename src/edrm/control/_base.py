"""The controller contract shared by every voltage-input task-space controller."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import NamedTuple, TypeVar

import numpy as np

from edrm.control._anti_windup import InnerLoopState

_Function = TypeVar("_Function", bound=Callable[..., object])

#: The numeric functions of the built-in laws (:func:`law_function`), in the order their modules defined them.
LAW_FUNCTIONS: list[Callable[..., object]] = []


def law_function(function: _Function) -> _Function:
    """Mark ``function`` as part of a built-in controller's law: written once, in the numeric subset numba compiles.

    The function stays plain Python (the readable classes call it, and importing a controller does not load
    numba); ``edrm.simulation`` registers every marked function with numba before it compiles a core, so that
    the compiled loops call the very same source (``numba.extending.register_jitable``).
    """
    LAW_FUNCTIONS.append(function)
    return function


class ReferenceSample(NamedTuple):
    """What the controller is asked to track at one instant.

    Attributes
    ----------
    path : numpy.ndarray, shape (m,)
        The desired path ``Vd(t)``, m.
    position : numpy.ndarray, shape (m,)
        The desired output ``hd(t)`` from the reference model (16), m.
    velocity : numpy.ndarray, shape (m,)
        ``hd'(t)``, m/s.
    acceleration : numpy.ndarray, shape (m,) or None
        ``hd''(t) = a0 (Vd - hd) - a1 hd'`` from eq. (16), m/s^2 (the simulator always fills it;
        None only where a caller builds a sample by hand for a controller that does not need it).
    """

    path: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray | None = None


def reference_acceleration(reference: ReferenceSample, controller: str) -> np.ndarray:
    """``reference.acceleration`` (m/s^2), or a ConfigError naming ``controller`` when the sample has none."""
    if reference.acceleration is None:
        from edrm.errors import ConfigError

        raise ConfigError(
            f"reference.acceleration: None is not allowed; {controller} needs hd'' (m/s^2): give it in the "
            "ReferenceSample (the simulator does)"
        )
    return reference.acceleration


class OuterLoopSample(NamedTuple):
    """What an outer loop measured and commanded on one sample: what its sampled update reads.

    Attributes
    ----------
    t : float
        Time, s.
    position : numpy.ndarray, shape (m,)
        The measured ``h``, m.
    task_error_rate : numpy.ndarray, shape (m,)
        ``xi' = h' - hd'``, m/s.
    command : numpy.ndarray, shape (m,)
        The commanded task acceleration ``v'`` (eq. 12), m/s^2.
    """

    t: float
    position: np.ndarray
    task_error_rate: np.ndarray
    command: np.ndarray


class ControlEvaluation(NamedTuple):
    """One evaluation of a controller.

    Attributes
    ----------
    voltages : numpy.ndarray, shape (n,)
        Commanded armature voltages ``u``, V (before any actuator saturation).
    state_derivative : numpy.ndarray, shape (n_states,)
        Continuous-time rate of the controller's own states.
    task_error : numpy.ndarray, shape (m,)
        ``xi = h - hd`` (eq. 18), m, as the controller measured it.
    inner : InnerLoopState or None
        Where the nominal inner loop (eq. 11) was evaluated, for anti-windup (None for a controller without one).
    outer : OuterLoopSample or None
        What the outer loop measured and commanded, for a sampled update that needs more than the task error.
    """

    voltages: np.ndarray
    state_derivative: np.ndarray
    task_error: np.ndarray
    inner: InnerLoopState | None = None
    outer: OuterLoopSample | None = None


class Controller(ABC):
    """A voltage-input controller with explicit internal state.

    Contract:

    * the controller is immutable; its state (a float vector of :attr:`n_states` entries,
      possibly empty) is passed in and returned, starting from :meth:`initial_state`;
    * :meth:`evaluate` maps the measured joint state ``(q, q')`` (rad, rad/s), the
      reference sample and the controller state to voltages and the state's rate, and
      must not modify its arguments;
    * :meth:`sampled_update` advances the state over one control period with the inputs of
      the evaluation held (zero-order hold); the default is exact for an integrator-free
      controller and forward Euler otherwise, and controllers with linear filters override it
      with their exact discretisation.

    The simulator evaluates the controller once per control period (sampled data) or at every
    integrator stage (continuous-time control, with the state integrated beside the plant's).
    """

    @property
    @abstractmethod
    def n_states(self) -> int:
        """Number of internal states."""

    @property
    def anti_windup_active(self) -> bool:
        """Whether a sample at a limit changes the state's update (:meth:`limited_update`).

        True for a controller with an ``anti_windup`` (:class:`~edrm.control.AntiWindup`) other than ``"none"``;
        a controller narrows it where no state can wind up (no corrective term, no integral gain).
        """
        windup = getattr(self, "anti_windup", None)
        return windup is not None and windup.active

    def initial_state(self) -> np.ndarray:
        """Controller state at t = 0: zeros, shape (n_states,)."""
        return np.zeros(self.n_states)

    def require_control_mode(self, mode: str) -> None:
        """Raise a ConfigError if this controller cannot run in ``mode`` (``simulation.control_mode``); default: any.

        ``"sampled"`` (zero-order hold) uses :meth:`sampled_update`, ``"continuous"`` the evaluation's state rate.
        """
        return None

    @abstractmethod
    def evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: ReferenceSample, state: np.ndarray
    ) -> ControlEvaluation:
        """Voltages and state rate at time ``t`` (s)."""

    def sampled_update(self, state: np.ndarray, evaluation: ControlEvaluation, period: float) -> np.ndarray:
        """State after one control period of ``period`` s with the evaluation's inputs held."""
        return state + period * evaluation.state_derivative

    def limited_update(
        self, state: np.ndarray, evaluation: ControlEvaluation, period: float, applied: np.ndarray
    ) -> np.ndarray:
        """:meth:`sampled_update` when the drive applied ``applied`` (shape (n,), V) instead of the voltages asked for.

        The simulator calls it only on a sample where a limit changed the voltages. With
        :attr:`anti_windup_active` it corrects the plain update through :meth:`_windup_update`, which
        controllers with integrating or estimating states override (``edrm.control._anti_windup``);
        otherwise the limit is ignored.
        """
        updated = self.sampled_update(state, evaluation, period)
        if not self.anti_windup_active:
            return updated
        return self._windup_update(state, updated, evaluation, period, applied)

    def limited_state_rate(self, evaluation: ControlEvaluation, applied: np.ndarray) -> np.ndarray:
        """The state's rate (continuous-time control) when the drive applied ``applied`` instead.

        See :meth:`limited_update`; the correction is :meth:`_windup_rate`.
        """
        if not self.anti_windup_active:
            return evaluation.state_derivative
        return self._windup_rate(evaluation, applied)

    def _windup_update(
        self, state: np.ndarray, updated: np.ndarray, evaluation: ControlEvaluation, period: float,
        applied: np.ndarray,
    ) -> np.ndarray:  # fmt: skip
        """``updated`` (the plain :meth:`sampled_update` of ``state``) corrected for the limit; default unchanged."""
        return updated

    def _windup_rate(self, evaluation: ControlEvaluation, applied: np.ndarray) -> np.ndarray:
        """The evaluation's state rate corrected for the limit; default unchanged."""
        return evaluation.state_derivative

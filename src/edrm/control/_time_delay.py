"""Time-delay estimation (TDE) task-space control: a sampled-data baseline."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from edrm._validation import as_vector, require_positive
from edrm.control._anti_windup import AntiWindup, InnerLoopState, task_acceleration_shortfall
from edrm.control._base import (
    ControlEvaluation,
    Controller,
    OuterLoopSample,
    ReferenceSample,
    law_function,
    reference_acceleration,
)
from edrm.control._inner_loop import nominal_inverse_dynamics, task_state
from edrm.control._search_space import SearchSpace, TunedGain
from edrm.errors import ConfigError
from edrm.models import ElectricallyDrivenArm

if TYPE_CHECKING:
    from edrm.control._registry import ControllerContext
    from edrm.control._scenario_view import ScenarioSections


#: Tuned defaults per task axis (config name ``tde``); see :class:`TimeDelayEstimationController`.
TDE_DEFAULTS: dict = {"kp": 40000.0, "kd": 400.0}

#: Relative tolerance on "``t`` is a multiple of the period" and "the update period is ``period``".
_GRID_TOLERANCE = 1e-6


# -- the law on one task axis, on the state vector [h_(k-1) (m), h_(k-2) (m), v'_(k-1) (m), samples seen] from
# index ``start``: the one source of the law, which the readable class and both compiled cores call
@law_function
def time_delay_estimate(period, position, state, start, m, axis):  # type: ignore[no-untyped-def]
    """``eta_hat = (h - 2 h_(k-1) + h_(k-2)) / T^2 - v'_(k-1)`` of axis ``axis`` (of m), m/s^2; 0 before two samples.

    The last period's lumped uncertainty (eq. 12) from the measured ``h`` (m) and the history; ``period`` T in s.
    """
    if state[start + 3 * m] < 2.0:
        return 0.0
    previous, before = state[start + axis], state[start + m + axis]
    return (position - 2.0 * previous + before) / (period * period) - state[start + 2 * m + axis]


@law_function
def time_delay_command(  # type: ignore[no-untyped-def]
    kp, kd, position, velocity, target, target_velocity, target_acceleration, estimate
):
    """The commanded ``v' = hd'' + kd (hd' - h') + kp (hd - h) - eta_hat`` of one axis, m/s^2.

    ``kp`` in 1/s^2, ``kd`` in 1/s, the measured ``h`` (m) and ``h'`` (m/s), the reference model's ``hd``, ``hd'``,
    ``hd''`` (eq. 16) and :func:`time_delay_estimate`.
    """
    return target_acceleration + kd * (target_velocity - velocity) + kp * (target - position) - estimate


@law_function
def time_delay_update(state, start, m, axis, position, command, shortfall):  # type: ignore[no-untyped-def]
    """Shift axis ``axis``'s history one sample (in place): ``h_(k-1) = h``, ``v'_(k-1) = v' + shortfall``.

    ``shortfall`` (m/s^2): what the drive's limits took from the command (0 on an unlimited sample), so that
    the history holds the acceleration the applied voltages commanded. :func:`time_delay_count` ends the sample.
    """
    state[start + m + axis] = state[start + axis]
    state[start + axis] = position
    state[start + 2 * m + axis] = command + shortfall


@law_function
def time_delay_count(state, start, m):  # type: ignore[no-untyped-def]
    """One more sample seen (the count stops at 2, all the estimate needs)."""
    state[start + 3 * m] = min(state[start + 3 * m] + 1.0, 2.0)


@dataclass(frozen=True, kw_only=True, eq=False)
class TimeDelayEstimationController(Controller):
    """Nominal task-space inverse dynamics + PD + a one-sample-old estimate of the uncertainty.

    Time-delay estimation (Youcef-Toumi & Ito 1990, "A time delay controller for systems with
    unknown dynamics", ASME J. Dyn. Sys. Meas. Control 112(1); Hsia & Gao 1990, "Robot
    manipulator control using decentralized linear time-invariant time-delayed joint
    controllers", IEEE ICRA) rests on one assumption: the lumped uncertainty changes little over
    one control period, so its value one sample ago, which the measurements reveal, is a good
    estimate of its value now.

    Inner loop (eq. 11) on the nominal model, as in the paper's controller:
    ``u = Dbar_hat J^-1 (v' - J' q') + Cbar_hat``, so that ``h'' = v' + eta`` (eq. 12-13).
    At control instant ``k`` (period ``T``), per task axis::

        h_k = phi(q_k)                                          (measured position, eq. 6)
        hdd_(k-1) = (h_k - 2 h_(k-1) + h_(k-2)) / T^2           (measured acceleration, central difference)
        eta_hat_k = hdd_(k-1) - v'_(k-1)                        (the uncertainty one sample late)
        v'_k = hd'' + kd (hd' - h') + kp (hd - h) - eta_hat_k   (h' = J q' measured)

    so that, when the estimate is exact, ``xi'' + kd xi' + kp xi = eta - eta_hat ~ T eta'``.
    The acceleration is formed from measured positions only, as a user without an
    accelerometer has to. The central difference is exactly the average of ``h''`` over
    ``[t_(k-2), t_k]`` weighted by a hat centred at ``t_(k-1)``; since ``h''`` jumps at every
    sample with the held voltages, it estimates the mean of the two one-sided values at
    ``t_(k-1)``, an error of half the jump (``~ 0.5 (M^-1 Mhat) (v'_(k-1) - v'_(k-2))``).
    The estimate is zero until two past samples exist (``k < 2``).

    Parameters
    ----------
    model : ElectricallyDrivenArm
        The nominal (controller-side, quasi-static) model: the hats of eq. (11).
    period : float
        The control period ``T``, s (> 0); it must equal the simulator's (checked in
        :meth:`sampled_update`).
    kp : array_like, scalar or shape (m,)
        Position gain, 1/s^2 (> 0).
    kd : array_like, scalar or shape (m,)
        Velocity gain, 1/s (> 0).
    anti_windup : AntiWindup
        On a saturated sample the history keeps the task acceleration the applied voltages achieve,
        ``v'_s = v'_c + J Dbar_hat^-1 (u_s - u_c)``, not the commanded one, so that the next estimate
        ``eta_hat = h''_(k-1) - v'_(k-1)`` does not count the shortfall as uncertainty (both modes; ``"none"``
        keeps the command).

    Notes
    -----
    *Sampled data only.* TDE is a discrete-time design: its "state" is the history
    ``[h_(k-1), h_(k-2), v'_(k-1), samples seen]`` (flattened, ``3 m + 1``
    entries; m, m, m/s^2, count capped at 2), not a continuous-time state. The
    evaluation's ``state_derivative`` is the difference quotient ``(next history - history) / T``,
    so that :meth:`sampled_update` (and also the base class's forward Euler) lands on the next
    history. In continuous-time simulation it would be meaningless, so :meth:`evaluate` raises
    :class:`~edrm.errors.ConfigError` when called at a time that is not a multiple of ``period``
    (which the continuous mode does at its integrator stages).

    *Tuning of the defaults* (``kp = w^2``, ``kd = 2 w`` with ``w = 200`` rad/s; about 20 runs of
    2 s on the ``paper`` preset, ``w`` in 20..800, checked at 10 s and with nominal factors 0.5,
    1.0, 1.15 and 1.3). The error falls as ``w`` rises (``w = 300``: half the error of ``w = 200``)
    until the one-sample delay of the estimate makes the loop ring (``w = 500``: total variation
    up 30 %) and diverge (``w = 800``). The margin shrinks when the nominal inertia
    overestimates the true one (nominal factor 1.3: ``w = 300`` diverges, ``w = 200`` does
    not), the classical TDE condition ``||I - M^-1 Mhat|| < 1``; ``w = 200`` keeps that margin.
    A first-order smoothing of the estimate was tried (gains 0.5, 0.2) and only added lag
    on this noiseless plant, so it is not offered. On ``paper`` (10 s): rms task error 9.9e-7 m,
    peak 22.3 V, total variation 222 V; with the exact model 1.3e-7 m.
    """

    model: ElectricallyDrivenArm
    period: float
    kp: np.ndarray = TDE_DEFAULTS["kp"]
    kd: np.ndarray = TDE_DEFAULTS["kd"]
    anti_windup: AntiWindup = field(default_factory=AntiWindup)

    def __post_init__(self) -> None:
        m = self.model.arm.n_task
        object.__setattr__(self, "period", require_positive("controller.period", self.period))
        object.__setattr__(self, "kp", as_vector("controller.kp", self.kp, m, positive=True))
        object.__setattr__(self, "kd", as_vector("controller.kd", self.kd, m, positive=True))

    @property
    def n_states(self) -> int:
        return 3 * self.model.arm.n_task + 1

    def unpack_state(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """``(h_(k-1), h_(k-2), v'_(k-1), samples seen)`` from the state vector."""
        m = self.model.arm.n_task
        return state[:m], state[m : 2 * m], state[2 * m : 3 * m], int(round(state[3 * m]))

    def uncertainty_estimate(self, position: np.ndarray, state: np.ndarray) -> np.ndarray:
        """``eta_hat_k`` (:func:`time_delay_estimate`), shape (m,), m/s^2, from the measured ``h_k`` (m) and history."""
        m = position.size
        return np.array([time_delay_estimate(self.period, position[i], state, 0, m, i) for i in range(m)])

    def evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: ReferenceSample, state: np.ndarray
    ) -> ControlEvaluation:
        samples = t / self.period
        if abs(samples - round(samples)) > _GRID_TOLERANCE * max(1.0, abs(samples)):
            raise ConfigError(
                f"controller.period: evaluated at t = {t!r} s, not a multiple of the period {self.period!r} s; "
                "time-delay estimation is a sampled-data design: use simulation.control_mode = 'sampled' "
                "with simulation.control_rate = 1 / period"
            )
        position, velocity, jacobian = task_state(self.model, q, qd)
        task_error = position - reference.position  # eq. 18
        m = position.size
        estimate = self.uncertainty_estimate(position, state)
        acceleration = reference_acceleration(reference, "TimeDelayEstimationController")
        command = np.array([
            time_delay_command(
                self.kp[i], self.kd[i], position[i], velocity[i], reference.position[i], reference.velocity[i],
                acceleration[i], estimate[i],
            )
            for i in range(m)
        ])  # fmt: skip
        voltages = nominal_inverse_dynamics(self.model, t, q, qd, jacobian, command)  # eq. 11
        outer = OuterLoopSample(t, position, velocity - reference.velocity, command)
        following = self._following(state, outer, np.zeros(m))
        return ControlEvaluation(
            voltages=voltages, state_derivative=(following - state) / self.period, task_error=task_error,
            inner=InnerLoopState(t, q, qd, jacobian), outer=outer,
        )  # fmt: skip

    @staticmethod
    def _following(state: np.ndarray, outer: OuterLoopSample | None, shortfall: np.ndarray) -> np.ndarray:
        """The state one sample on (:func:`time_delay_update`), the command held short by ``shortfall`` (m/s^2)."""
        assert outer is not None  # evaluate fills it
        following = np.array(state, dtype=float)
        m = outer.position.size
        for i in range(m):
            time_delay_update(following, 0, m, i, outer.position[i], outer.command[i], shortfall[i])
        time_delay_count(following, 0, m)
        return following

    def _windup_update(
        self, state: np.ndarray, updated: np.ndarray, evaluation: ControlEvaluation, period: float,
        applied: np.ndarray,
    ) -> np.ndarray:  # fmt: skip
        # remember the acceleration the applied voltages commanded, not the asked one
        shortfall = task_acceleration_shortfall(self.model, evaluation.inner, evaluation.voltages, applied)
        return self._following(state, evaluation.outer, shortfall)

    def require_period(self, period: float) -> None:
        """Raise :class:`~edrm.errors.ConfigError` unless ``period`` (s, the simulator's) is the controller's."""
        if not math.isclose(period, self.period, rel_tol=_GRID_TOLERANCE):
            raise ConfigError(
                f"controller.period: {self.period!r} s is not the simulator's control period {period!r} s; "
                "they must agree for time-delay estimation"
            )

    def sampled_update(self, state: np.ndarray, evaluation: ControlEvaluation, period: float) -> np.ndarray:
        self.require_period(period)
        return self._following(state, evaluation.outer, np.zeros(evaluation.task_error.size))


#: What ``edrm tune`` searches for tde: its error-dynamics gains on a log scale, one value for every axis.
SEARCH_SPACE = SearchSpace(
    "tde",
    (
        TunedGain("kp", 100.0, 1e6, "log", "1/s²", key="controllers.tde.kp"),
        TunedGain("kd", 1.0, 4000.0, "log", "1/s", key="controllers.tde.kd"),
    ),
)


def build_controller(context: ControllerContext) -> TimeDelayEstimationController:
    """TDE with the gains of ``[controllers.tde]`` (the registry's builder); it needs sampled-data control."""
    if context.options.control_mode != "sampled":
        raise ConfigError(
            "controller.kind: 'tde' estimates the uncertainty from past samples and needs "
            "simulation.control_mode = 'sampled'"
        )
    gains = context.scenario.controllers.tde
    return TimeDelayEstimationController(
        model=context.nominal,
        period=context.options.period,
        kp=gains.kp,  # scalar or list: __post_init__ makes it a vector
        kd=gains.kd,  # scalar or list: __post_init__ makes it a vector
        anti_windup=context.anti_windup,
    )


def search_space(scenario: ScenarioSections) -> SearchSpace:
    """:data:`SEARCH_SPACE`, whatever the scenario."""
    return SEARCH_SPACE

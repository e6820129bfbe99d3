"""Linear active disturbance rejection control (ADRC) in task space: a baseline."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from edrm._validation import as_vector
from edrm.control._anti_windup import (
    WINDUP_BACK_CALCULATION,
    WINDUP_NONE,
    AntiWindup,
    InnerLoopState,
    task_acceleration_shortfall,
)
from edrm.control._base import ControlEvaluation, Controller, ReferenceSample, law_function, reference_acceleration
from edrm.control._inner_loop import nominal_inverse_dynamics, task_state
from edrm.control._search_space import SearchSpace, TunedGain
from edrm.models import ElectricallyDrivenArm

if TYPE_CHECKING:
    from edrm.control._registry import ControllerContext
    from edrm.control._scenario_view import ScenarioSections


#: Tuned defaults per task axis, rad/s (config name ``adrc``); see :class:`ActiveDisturbanceRejectionController`.
ADRC_DEFAULTS: dict = {"observer_bandwidth": 800.0, "controller_bandwidth": 300.0}


# -- the law on one task axis, on its observer state zeta = state[start : start + 3]: the one source of the law,
# which the readable class and both compiled cores call
@law_function
def adrc_command(kp, kd, reference_acceleration, state, start):  # type: ignore[no-untyped-def]
    """The commanded ``v' = hd'' - kp zeta1 - kd zeta2 - zeta3``, m/s^2 (``kp`` 1/s^2, ``kd`` 1/s, ``hd''`` m/s^2)."""
    return reference_acceleration + (-kp * state[start] - kd * state[start + 1] - state[start + 2])


@law_function
def adrc_update(observer, axis, kp, kd, state, start, task_error, windup, shortfall):  # type: ignore[no-untyped-def]
    """The observer's zero-order-hold step over one period (in place), its inputs ``[xi, v' - hd'']`` held.

    ``observer`` (m, 3, 5): ``[A_d | B_d]`` of each axis
    (:meth:`ActiveDisturbanceRejectionController.discrete_observer`); ``task_error`` xi (m). With ``windup`` (a
    ``WINDUP_*`` code) other than NONE the observer takes the input the drive achieved, ``v' + shortfall`` (m/s^2).
    """
    z0, z1, z2 = state[start], state[start + 1], state[start + 2]
    offset = -kp * z0 - kd * z1 - z2
    for row in range(3):
        state[start + row] = (
            observer[axis, row, 0] * z0 + observer[axis, row, 1] * z1 + observer[axis, row, 2] * z2
            + observer[axis, row, 3] * task_error + observer[axis, row, 4] * offset
        )  # fmt: skip
        if windup != WINDUP_NONE:
            state[start + row] += observer[axis, row, 4] * shortfall


@dataclass(frozen=True, kw_only=True, eq=False)
class ActiveDisturbanceRejectionController(Controller):
    """Nominal task-space inverse dynamics + a linear extended-state observer (ESO) + PD on its estimates.

    Linear ADRC with bandwidth parametrisation (Gao 2003, "Scaling and bandwidth-parameterization
    based controller tuning", Proc. American Control Conference; Han 2009, "From PID to active
    disturbance rejection control", IEEE Trans. Industrial Electronics 56(3)). The inner loop
    (eq. 11) on the nominal model, as in the paper's controller,
    ``u = Dbar_hat J^-1 (v' - J' q') + Cbar_hat``, leaves per task axis the double integrator
    ``h'' = v' + f`` with the total disturbance ``f = eta`` (eq. 12-13). The ESO estimates
    ``(h, h', f)`` from the measured ``h`` and the commanded ``v'``::

        z1' = z2 + b1 (h - z1)
        z2' = z3 + v' + b2 (h - z1)          b1 = 3 w_o, b2 = 3 w_o^2, b3 = w_o^3
        z3' = b3 (h - z1)                     (observer poles all at -w_o)

    and the control law cancels the estimate and adds PD on the estimated state::

        v' = hd'' + kd (hd' - z2) + kp (hd - z1) - z3,    kp = w_c^2, kd = 2 w_c

    (closed-loop poles at ``-w_c``, twice, when the estimates have converged). The measured
    ``h' = J q'`` is not used: the ESO supplies the rate, as in the published design. Assumed:
    ``f`` varies slowly against ``w_o`` (a constant ``f`` is estimated exactly in steady state)
    and the observer is fast against the loop (``w_o`` a few times ``w_c``).

    Parameters
    ----------
    model : ElectricallyDrivenArm
        The nominal (controller-side, quasi-static) model: the hats of eq. (11).
    observer_bandwidth : array_like, scalar or shape (m,)
        ``w_o``, rad/s (> 0).
    controller_bandwidth : array_like, scalar or shape (m,)
        ``w_c``, rad/s (> 0).
    anti_windup : AntiWindup
        While the drive saturates, the observer is fed the task acceleration the applied voltages achieve,
        ``v'_s = v'_c + J Dbar_hat^-1 (u_s - u_c)``, instead of the commanded ``v'_c`` (otherwise it would
        take the shortfall for a disturbance and wind up its estimate ``z3``); both modes do this, ``"none"``
        feeds the command.

    Notes
    -----
    *State and its start.* The state holds the observer relative to the reference,
    ``zeta = (z1 - hd, z2 - hd', z3)`` per axis (flattened axis by axis, ``3 m`` entries: m, m/s,
    m/s^2), so the zero initial state starts the observer at the reference, at rest, with no
    disturbance estimate. The simulator starts the reference at the measured position
    (``hd(0) = h(0)``, ``hd'(0) = 0``), so this is the observer started on the first
    measurement without any argument to :meth:`initial_state`. The ESO above is unchanged by
    the change of variables: ``zeta1' = zeta2 + b1 (xi - zeta1)``,
    ``zeta2' = zeta3 + (v' - hd'') + b2 (xi - zeta1)``, ``zeta3' = b3 (xi - zeta1)``, with
    ``xi = h - hd`` and ``v' - hd'' = -kp zeta1 - kd zeta2 - zeta3``.

    *Sampled data.* :meth:`sampled_update` is the exact zero-order-hold discretisation of the
    observer for the held measurement and the held command (``xi`` and ``v' - hd''`` held over
    the period; ``scipy.linalg.expm`` of the augmented matrix); :meth:`evaluate`'s
    ``state_derivative`` is the continuous observer rate.

    *Tuning of the defaults* (``w_o = 800``, ``w_c = 300`` rad/s; about 25 runs of 2 s on the
    ``paper`` preset, ``w_c`` in 50..600, ``w_o`` in 200..2000, checked at 10 s and with nominal
    factors 0.5, 1.0 and 1.3). The error falls as both bandwidths rise until the loop, which the
    30 % input-gain error (``M^-1 Mhat = 0.7``) and the one-sample hold make marginal, starts
    to ring (the voltages' total variation rises from ~85 V to ~300 V in 2 s at ``(400, 1200)``)
    and then diverges (``w_o >= 1500`` with ``w_c >= 300``; ``w_o = 2000`` at any ``w_c`` tried).
    ``(300, 1000)`` is as accurate but rings with a 0.5 nominal factor; ``(300, 800)`` keeps that
    margin. On ``paper`` (10 s): rms task error 4.2e-6 m, peak 24.8 V, total variation 227 V;
    with the exact model 4.9e-7 m. The peak error (1.3e-4 m) is the start transient.
    """

    model: ElectricallyDrivenArm
    observer_bandwidth: np.ndarray = ADRC_DEFAULTS["observer_bandwidth"]
    controller_bandwidth: np.ndarray = ADRC_DEFAULTS["controller_bandwidth"]
    anti_windup: AntiWindup = field(default_factory=AntiWindup)
    _discrete_cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        m = self.model.arm.n_task
        object.__setattr__(
            self,
            "observer_bandwidth",
            as_vector("controller.observer_bandwidth", self.observer_bandwidth, m, positive=True),
        )
        object.__setattr__(
            self,
            "controller_bandwidth",
            as_vector("controller.controller_bandwidth", self.controller_bandwidth, m, positive=True),
        )

    @property
    def n_states(self) -> int:
        return 3 * self.model.arm.n_task

    @property
    def observer_gains(self) -> np.ndarray:
        """``[b1, b2, b3]`` per axis, shape (m, 3): ``3 w_o, 3 w_o^2, w_o^3``."""
        w = self.observer_bandwidth
        return np.stack((3.0 * w, 3.0 * w**2, w**3), axis=1)

    @property
    def controller_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """``(kp, kd)`` per axis, shapes (m,): ``w_c^2`` (1/s^2) and ``2 w_c`` (1/s)."""
        w = self.controller_bandwidth
        return w**2, 2.0 * w

    @cached_property
    def _observer_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Per axis ``zeta' = A zeta + B [xi, v' - hd'']``: ``A`` shape (m, 3, 3), ``B`` shape (m, 3, 2)."""
        gains = self.observer_gains
        m = gains.shape[0]
        a = np.zeros((m, 3, 3))
        a[:, :, 0] = -gains
        a[:, 0, 1] = 1.0
        a[:, 1, 2] = 1.0
        b = np.zeros((m, 3, 2))
        b[:, :, 0] = gains
        b[:, 1, 1] = 1.0
        return a, b

    def _discrete_observer(self, period: float) -> tuple[np.ndarray, np.ndarray]:
        """Zero-order-hold ``(A_d, B_d)`` per axis for ``period`` s, shapes (m, 3, 3) and (m, 3, 2)."""
        cached = self._discrete_cache.get(period)
        if cached is None:
            import scipy.linalg  # here, so that importing edrm (and validating a scenario) does not load it

            a, b = self._observer_matrices
            m = a.shape[0]
            a_d, b_d = np.empty_like(a), np.empty_like(b)
            for axis in range(m):
                block = np.zeros((5, 5))
                block[:3, :3] = a[axis]
                block[:3, 3:] = b[axis]
                exponential = scipy.linalg.expm(block * period)
                a_d[axis], b_d[axis] = exponential[:3, :3], exponential[:3, 3:]
            cached = (a_d, b_d)
            self._discrete_cache[period] = cached
        return cached

    def discrete_observer(self, period: float) -> np.ndarray:
        """``[A_d | B_d]`` per axis for ``period`` s, shape (m, 3, 5): what :func:`adrc_update` takes."""
        a_d, b_d = self._discrete_observer(period)
        return np.ascontiguousarray(np.concatenate((a_d, b_d), axis=2))

    def observer_estimates(
        self, reference: ReferenceSample, state: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(z1, z2, z3)``: estimated ``h`` (m), ``h'`` (m/s) and ``f`` (m/s^2), each shape (m,)."""
        zeta = state.reshape(self.model.arm.n_task, 3)
        return reference.position + zeta[:, 0], reference.velocity + zeta[:, 1], zeta[:, 2].copy()

    def evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: ReferenceSample, state: np.ndarray
    ) -> ControlEvaluation:
        position, _, jacobian = task_state(self.model, q, qd)
        task_error = position - reference.position  # eq. 18
        kp, kd = self.controller_gains
        m = task_error.size
        acceleration = reference_acceleration(reference, "ActiveDisturbanceRejectionController")
        command = np.array([adrc_command(kp[i], kd[i], acceleration[i], state, 3 * i) for i in range(m)])
        voltages = nominal_inverse_dynamics(self.model, t, q, qd, jacobian, command)  # eq. 11
        zeta = state.reshape(m, 3)
        a, b = self._observer_matrices
        offset = np.array([adrc_command(kp[i], kd[i], 0.0, state, 3 * i) for i in range(m)])  # v' - hd''
        inputs = np.stack((task_error, offset), axis=1)
        rate = np.einsum("kij,kj->ki", a, zeta) + np.einsum("kij,kj->ki", b, inputs)
        return ControlEvaluation(
            voltages=voltages, state_derivative=rate.ravel(), task_error=task_error,
            inner=InnerLoopState(t, q, qd, jacobian),
        )  # fmt: skip

    def _observer_step(
        self, state: np.ndarray, evaluation: ControlEvaluation, period: float, windup: int, shortfall: np.ndarray
    ) -> np.ndarray:
        """The state one period on (:func:`adrc_update` per axis)."""
        observer = self.discrete_observer(period)
        kp, kd = self.controller_gains
        following = np.array(state, dtype=float)
        for i in range(evaluation.task_error.size):
            adrc_update(observer, i, kp[i], kd[i], following, 3 * i, evaluation.task_error[i], windup, shortfall[i])
        return following

    def _windup_update(
        self, state: np.ndarray, updated: np.ndarray, evaluation: ControlEvaluation, period: float,
        applied: np.ndarray,
    ) -> np.ndarray:  # fmt: skip
        # the observer takes the input the drive achieved: the command plus the shortfall
        shortfall = task_acceleration_shortfall(self.model, evaluation.inner, evaluation.voltages, applied)
        return self._observer_step(state, evaluation, period, WINDUP_BACK_CALCULATION, shortfall)

    def _windup_rate(self, evaluation: ControlEvaluation, applied: np.ndarray) -> np.ndarray:
        shortfall = task_acceleration_shortfall(self.model, evaluation.inner, evaluation.voltages, applied)
        _, b = self._observer_matrices
        return (evaluation.state_derivative.reshape(-1, 3) + b[:, :, 1] * shortfall[:, None]).ravel()

    def sampled_update(self, state: np.ndarray, evaluation: ControlEvaluation, period: float) -> np.ndarray:
        return self._observer_step(state, evaluation, period, WINDUP_NONE, np.zeros(evaluation.task_error.size))


#: What ``edrm tune`` searches for ADRC: both bandwidths on a log scale, one value for every axis.
SEARCH_SPACE = SearchSpace(
    "adrc",
    (
        TunedGain("observer_bandwidth", 20.0, 5000.0, "log", "rad/s", key="controllers.adrc.observer_bandwidth"),
        TunedGain("controller_bandwidth", 5.0, 2000.0, "log", "rad/s", key="controllers.adrc.controller_bandwidth"),
    ),
)


def build_controller(context: ControllerContext) -> ActiveDisturbanceRejectionController:
    """ADRC with the gains of ``[controllers.adrc]`` (the registry's builder)."""
    gains = context.scenario.controllers.adrc
    return ActiveDisturbanceRejectionController(
        model=context.nominal,
        observer_bandwidth=gains.observer_bandwidth,  # scalar or list: __post_init__ makes it a vector
        controller_bandwidth=gains.controller_bandwidth,  # scalar or list: __post_init__ makes it a vector
        anti_windup=context.anti_windup,
    )


def search_space(scenario: ScenarioSections) -> SearchSpace:
    """:data:`SEARCH_SPACE`, whatever the scenario."""
    return SEARCH_SPACE

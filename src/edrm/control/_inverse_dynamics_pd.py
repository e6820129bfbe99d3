"""Nominal inverse dynamics with a PD (or PID) outer loop: the paper's loops without its uncertainty model."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from edrm._validation import as_vector, require_non_negative
from edrm.control._anti_windup import WINDUP_NONE, AntiWindup, InnerLoopState, holds, task_acceleration_shortfall
from edrm.control._base import ControlEvaluation, Controller, ReferenceSample
from edrm.control._inner_loop import nominal_inverse_dynamics, task_state
from edrm.control._proposed import filter_step, robust_command, windup_code
from edrm.control._search_space import SearchSpace, TunedGain
from edrm.models import ElectricallyDrivenArm

if TYPE_CHECKING:
    from edrm.control._registry import ControllerContext
    from edrm.control._scenario_view import ScenarioSections


@dataclass(frozen=True, kw_only=True, eq=False)
class InverseDynamicsPD(Controller):
    """Computed torque in task space on the nominal model, with the paper's PD outer loop.

    ``v' = a0 (Vd - ki integral(xi)) - a1 h' - a0 h`` (eq. 14 with ``V = Vd - ki integral(xi)``) and
    ``u = J^T (Mhat v' + Hhat)`` (eq. 11). With ``ki = 0`` (the default) this is exactly the
    paper's controller with its corrective term off (``mu = 0``): the ablation baseline, exposed as
    a controller of its own. ``ki > 0`` adds an integral action on the task error (a PID outer
    loop), the textbook remedy for a constant part of the lumped uncertainty.

    Design: Khatib (1987), "A unified approach for motion and force control of robot manipulators:
    the operational space formulation", IEEE J. Robotics and Automation 3(1) (task-space inverse
    dynamics); the outer loop is the paper's eq. (14) with its reference model (16).

    Assumptions: the nominal model is used as if exact; what it misses (eta, eq. 13) is left to the
    PD loop's stiffness a0 (and to ki). Gains: a0, a1 as the paper's (8000 1/s^2, 80 1/s) and
    ki = 0: no tuning, by construction the paper's ablation.

    Parameters
    ----------
    model : ElectricallyDrivenArm
        The nominal model.
    a0, a1 : array_like, shape (m,)
        Outer-loop gains, 1/s^2 and 1/s.
    integral_gain : float
        ``ki``, 1/s (>= 0).
    anti_windup : AntiWindup
        With ``ki > 0``, what the integral does while the drive saturates: back-calculation
        ``z' = xi - e / (ki T_t)`` with the command's shortfall ``e = J Dbar_hat^-1 (u_s - u_c) / a0`` (the
        integral term ``-ki z`` then moves to what was achieved at the rate ``1 / T_t``), or conditional
        integration (``z`` holds while its update would widen ``e``).
    """

    model: ElectricallyDrivenArm
    a0: np.ndarray
    a1: np.ndarray
    integral_gain: float = 0.0
    anti_windup: AntiWindup = field(default_factory=AntiWindup)
    _size: int = field(default=0, repr=False)

    def __post_init__(self) -> None:
        m = self.model.arm.n_task
        object.__setattr__(self, "a0", as_vector("controllers.inverse-dynamics-pd.a0", self.a0, m, positive=True))
        object.__setattr__(self, "a1", as_vector("controllers.inverse-dynamics-pd.a1", self.a1, m, positive=True))
        object.__setattr__(
            self,
            "integral_gain",
            require_non_negative("controllers.inverse-dynamics-pd.integral_gain", self.integral_gain),
        )
        object.__setattr__(self, "_size", m)

    @property
    def n_states(self) -> int:
        return self._size  # the integral of xi per axis

    def evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: ReferenceSample, state: np.ndarray
    ) -> ControlEvaluation:
        position, velocity, jacobian = task_state(self.model, q, qd)
        task_error = position - reference.position
        task_error_rate = velocity - reference.velocity
        mu = self._integral_gains
        outer = np.array([
            robust_command(
                self.a0[i], self.a1[i], mu, i, self.integral_gain > 0.0, position[i], velocity[i], task_error[i],
                task_error_rate[i], reference.path[i], state, i,
            )
            for i in range(task_error.size)
        ])  # fmt: skip
        voltages = nominal_inverse_dynamics(self.model, t, q, qd, jacobian, outer)
        return ControlEvaluation(
            voltages=voltages, state_derivative=task_error, task_error=task_error,
            inner=InnerLoopState(t, q, qd, jacobian),
        )  # fmt: skip

    @property
    def anti_windup_active(self) -> bool:
        return self.integral_gain > 0.0 and self.anti_windup.active

    @property
    def _integral_gains(self) -> np.ndarray:
        """``mu = [ki, 0, 0]`` per axis, shape (m, 3): the paper's corrective gains that make its law this one."""
        mu = np.zeros((self._size, 3))
        mu[:, 0] = self.integral_gain
        return mu

    def corrective_arrays(self, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(mu (m, 3), A_d (1, 1), B_d (1,), G_d (m, 1))``: the paper's filter with p = 1, a(s) = s, for ``period`` s.

        The integral ``z + T xi`` is the exact zero-order-hold integrator (``A_d = 1``, ``B_d = T``);
        back-calculation's input is ``G_d = -T / (ki T_t)`` (zeros unless that mode is active).
        """
        windup_input = np.zeros((self._size, 1))
        if self.anti_windup_active and self.anti_windup.mode == "back-calculation":
            windup_input[:] = -period / (self.integral_gain * self.anti_windup.tracking_time)
        return self._integral_gains, np.ones((1, 1)), np.array([period]), windup_input

    def sampled_update(self, state: np.ndarray, evaluation: ControlEvaluation, period: float) -> np.ndarray:
        arrays = self.corrective_arrays(period)
        return filter_step(arrays, state, evaluation.task_error, WINDUP_NONE, np.zeros(self._size))

    def _windup_update(
        self, state: np.ndarray, updated: np.ndarray, evaluation: ControlEvaluation, period: float,
        applied: np.ndarray,
    ) -> np.ndarray:  # fmt: skip
        shortfall = task_acceleration_shortfall(self.model, evaluation.inner, evaluation.voltages, applied) / self.a0
        windup = windup_code(self.anti_windup, self.anti_windup_active)
        return filter_step(self.corrective_arrays(period), state, evaluation.task_error, windup, shortfall)

    def _windup_rate(self, evaluation: ControlEvaluation, applied: np.ndarray) -> np.ndarray:
        """The integral's rate (continuous-time control) on a saturated sample."""
        shortfall = task_acceleration_shortfall(self.model, evaluation.inner, evaluation.voltages, applied) / self.a0
        if self.anti_windup.mode == "back-calculation":
            return evaluation.state_derivative - shortfall / (self.integral_gain * self.anti_windup.tracking_time)
        change = -self.integral_gain * evaluation.state_derivative
        return np.where(holds(shortfall, change), 0.0, evaluation.state_derivative)


#: What ``edrm tune`` searches for inverse-dynamics-pd: the integral gain (its PD gains are a0 and a1, which set the
#: reference model and are never tuned); 0 is the PD controller.
SEARCH_SPACE = SearchSpace(
    "inverse-dynamics-pd",
    (TunedGain("integral_gain", 0.0, 200.0, "linear", "1/s", key="controllers.inverse-dynamics-pd.integral_gain"),),
)


def build_controller(context: ControllerContext) -> InverseDynamicsPD:
    """The paper's loops with ``a0``, ``a1`` and ``[controllers.inverse-dynamics-pd]`` (the registry's builder)."""
    return InverseDynamicsPD(
        model=context.nominal, a0=context.a0, a1=context.a1,
        integral_gain=context.scenario.controllers.inverse_dynamics_pd.integral_gain, anti_windup=context.anti_windup,
    )  # fmt: skip


def search_space(scenario: ScenarioSections) -> SearchSpace:
    """:data:`SEARCH_SPACE`, whatever the scenario."""
    return SEARCH_SPACE

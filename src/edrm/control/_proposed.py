"""The paper's robust task-space controller (eq. 11, 14, 16, 32 realised as in docs/design.md section 3)."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from edrm._validation import as_vector
from edrm.control._anti_windup import (
    WINDUP_BACK_CALCULATION,
    WINDUP_CONDITIONAL,
    WINDUP_NONE,
    AntiWindup,
    InnerLoopState,
    back_calculation_gains,
    holds,
    task_acceleration_shortfall,
)
from edrm.control._base import ControlEvaluation, Controller, ReferenceSample, law_function
from edrm.control._inner_loop import nominal_inverse_dynamics, task_state
from edrm.control._search_space import SearchSpace, TunedGain
from edrm.control._uncertainty_model import corrective_filter_matrices, lqr_gains, place_gains
from edrm.errors import ConfigError
from edrm.models import ElectricallyDrivenArm

if TYPE_CHECKING:
    from edrm.control._registry import ControllerContext
    from edrm.control._scenario_view import ScenarioSections


# -- the law on one task axis, on its filter states z = state[start : start + p]: the one source of the law, which
# the readable classes (this one and InverseDynamicsPD) and both compiled cores call
@law_function
def robust_command(  # type: ignore[no-untyped-def]
    a0, a1, mu, axis, corrective, position, velocity, task_error, task_error_rate, path, state, start
):
    """The commanded ``v' = a0 (Vd + V') - a1 h' - a0 h`` (eq. 14) of axis ``axis``, m/s^2.

    ``V' = -mu_p xi - mu_(p+1) xi' - sum_s mu_s z_s`` (eq. 20, 32 realised) when ``corrective``, else 0; ``mu``
    (m, p + 2) the corrective gains, ``a0`` (1/s^2) and ``a1`` (1/s) this axis's outer-loop gains, the measured
    ``h`` (m) and ``h'`` (m/s), ``xi = h - hd`` (m), ``xi'`` (m/s) and the path ``Vd`` (m).
    """
    p = mu.shape[1] - 2
    offset = 0.0
    if corrective:
        filtered = 0.0
        for s in range(p):
            filtered += mu[axis, s] * state[start + s]
        offset = -mu[axis, p] * task_error - mu[axis, p + 1] * task_error_rate - filtered
    return a0 * (path + offset) - a1 * velocity - a0 * position


@law_function
def filter_update(  # type: ignore[no-untyped-def]
    transition, filter_input, mu, axis, state, start, task_error, windup, shortfall, windup_input, scratch
):
    """The filter states one period on (in place): ``z = A_d z + B_d xi``, xi (m) held (zero-order hold).

    ``transition`` A_d (p, p) and ``filter_input`` B_d (p,) (:meth:`TaskSpaceRobustController.corrective_arrays`);
    ``scratch``: p floats. On a sample the drive's limits changed, ``windup`` (a ``WINDUP_*`` code) with the
    command's shortfall ``e = V'_s - V'_c`` (m): back-calculation adds ``G_d e`` (``windup_input`` (m, p)); the
    conditional mode keeps the axis's states when their update would widen ``e``.
    """
    p = transition.shape[0]
    for row in range(p):
        value = 0.0
        for col in range(p):
            value += state[start + col] * transition[row, col]
        scratch[row] = value + task_error * filter_input[row]
    if windup == WINDUP_BACK_CALCULATION:
        for row in range(p):
            scratch[row] += windup_input[axis, row] * shortfall
    elif windup == WINDUP_CONDITIONAL:
        change = 0.0  # of V'
        for row in range(p):
            change -= mu[axis, row] * (scratch[row] - state[start + row])
        if shortfall != 0.0 and change * shortfall < 0.0:
            return
    for row in range(p):
        state[start + row] = scratch[row]


def filter_step(
    arrays: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], state: np.ndarray, task_error: np.ndarray,
    windup: int, shortfall: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """The state (m p,) one period on, :func:`filter_update` per axis; ``arrays`` = ``(mu, A_d, B_d, G_d)``."""
    mu, transition, filter_input, windup_input = arrays
    p = transition.shape[0]
    following, scratch = np.array(state, dtype=float), np.empty(p)
    for i in range(task_error.size):
        filter_update(
            transition, filter_input, mu, i, following, i * p, task_error[i], windup, shortfall[i], windup_input,
            scratch,
        )  # fmt: skip
    return following


def windup_code(anti_windup: AntiWindup, active: bool) -> int:
    """The ``WINDUP_*`` code of a controller's anti-windup (NONE where it is off or nothing can wind up)."""
    if not active:
        return WINDUP_NONE
    return WINDUP_BACK_CALCULATION if anti_windup.mode == "back-calculation" else WINDUP_CONDITIONAL


@dataclass(frozen=True, kw_only=True, eq=False)
class TaskSpaceRobustController(Controller):
    """Nominal task-space inverse dynamics + linear outer loop + uncertainty-model corrective term.

    Inner loop (eq. 11) on the nominal model: ``v = Mhat v' + Hhat``, ``u = J^T v``. It is
    evaluated in the equivalent joint form ``u = Dbar_hat J^-1 (v' - J' q') + Cbar_hat``, which
    avoids forming ``J^-T`` (the two are identical by eq. 9-10).

    Outer loop (eq. 14): ``v' = a0 V - a1 h' - a0 h``.

    Corrective term (eq. 32, realised without measuring ``xi''``, docs/design.md section 3), per axis::

        V = Vd + V',   V' = -mu_w1 xi - mu_w2 xi' - [mu_0 ... mu_(p-1)] w,   w' = A_f w + B_f xi

    with ``w`` the states of the filter ``1 / a(s)``, ``a(s) = s^p - alpha_1 s^(p-1) - ... - alpha_p``
    (eq. 28). For ``p = 1``, ``alpha_1 = 0``, ``w`` is the integral of ``xi``.

    Parameters
    ----------
    model : ElectricallyDrivenArm
        The nominal (controller-side, quasi-static) model: the hats of eq. (11).
    a0, a1 : array_like, shape (m,)
        Outer-loop gains per task axis, 1/s^2 and 1/s (the diagonals of the paper's a0, a1).
    alpha : array_like, shape (p,)
        Coefficients of the uncertainty model (28), shared by all axes.
    mu : array_like, shape (m, p + 2)
        Corrective gains per axis ``[mu_0 ... mu_(p-1), mu_w1, mu_w2]`` (eq. 32).
    corrective : bool
        False switches the corrective term off (``mu = 0``, ``V = Vd``): the ablation baseline,
        i.e. nominal inverse dynamics with a PD outer loop.
    anti_windup : AntiWindup
        What the filter states do while the drive saturates. The shortfall of the corrective command,
        ``e = V'_s - V'_c = J Dbar_hat^-1 (u_s - u_c) / a0`` per axis (the inner loop read backwards, divided by the
        outer loop's ``a0``), drives back-calculation, ``w' = A_f w + B_f xi - K e`` with ``K`` placing every
        eigenvalue of ``A_f - K mu_f`` at ``-1 / T_t`` (:func:`~edrm.control._anti_windup.back_calculation_gains`),
        or holds an axis's states (conditional integration) while its update would widen ``e``.

    Notes
    -----
    In sampled-data operation the filter is discretised exactly for a task error held over the
    control period (zero-order hold), so for ``p = 1`` the integral is the rectangle sum.
    """

    model: ElectricallyDrivenArm
    a0: np.ndarray
    a1: np.ndarray
    alpha: np.ndarray
    mu: np.ndarray
    corrective: bool = True
    anti_windup: AntiWindup = field(default_factory=AntiWindup)
    _discrete_cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        m = self.model.arm.n_task
        object.__setattr__(self, "a0", as_vector("controller.a0", self.a0, m, positive=True))
        object.__setattr__(self, "a1", as_vector("controller.a1", self.a1, m, positive=True))
        alpha = np.atleast_1d(np.asarray(self.alpha, dtype=float))
        if alpha.ndim != 1 or alpha.size < 1 or not np.all(np.isfinite(alpha)):
            raise ConfigError(
                f"controller.alpha: {self.alpha!r} is not allowed; p >= 1 finite coefficients are required"
            )
        object.__setattr__(self, "alpha", alpha)
        try:
            given = np.asarray(self.mu, dtype=float)
        except (TypeError, ValueError):  # ragged rows or not numbers
            raise ConfigError(
                f"controller.gains.mu: {self.mu!r} is not allowed; numbers, one row of p + 2 gains or one such row per "
                "axis, are required"
            ) from None
        mu = given
        if mu.ndim == 1:
            mu = np.broadcast_to(mu, (m, mu.size)).copy()
        if mu.shape != (m, alpha.size + 2):
            raise ConfigError(
                f"controller.gains.mu: {given.tolist()!r} is not allowed; p + 2 = {alpha.size + 2} gains per axis "
                f"(one row, or {m} rows) are required for p = {alpha.size} (or design them with "
                "gains.method = 'lqr' or 'place')"
            )
        if not np.all(np.isfinite(mu)):
            raise ConfigError("controller.gains.mu: all gains must be finite")
        mu.setflags(write=False)
        object.__setattr__(self, "mu", mu)
        if not isinstance(self.anti_windup, AntiWindup):
            raise ConfigError(f"anti_windup: an AntiWindup is required, got {type(self.anti_windup).__name__}")
        if self.corrective and self.anti_windup.mode == "back-calculation":
            self._back_calculation  # noqa: B018  # its design can fail: at construction, not in a run

    @property
    def order(self) -> int:
        """``p``, the order of the uncertainty model (28)."""
        return int(self.alpha.size)

    @property
    def n_states(self) -> int:
        return self.model.arm.n_task * self.order

    @cached_property
    def _filter(self) -> tuple[np.ndarray, np.ndarray]:
        return corrective_filter_matrices(self.alpha)

    def _discrete_filter(self, period: float) -> tuple[np.ndarray, np.ndarray]:
        """Zero-order-hold discretisation ``(A_d, B_d)`` of the filter for ``period`` s."""
        cached = self._discrete_cache.get(period)
        if cached is None:
            import scipy.linalg  # here, so that importing edrm (and validating a scenario) does not load it

            a_f, b_f = self._filter
            p = a_f.shape[0]
            block = np.zeros((p + 1, p + 1))
            block[:p, :p] = a_f
            block[:p, p] = b_f
            exponential = scipy.linalg.expm(block * period)
            cached = (exponential[:p, :p].copy(), exponential[:p, p].copy())
            self._discrete_cache[period] = cached
        return cached

    def corrective_offset(self, task_error: np.ndarray, task_error_rate: np.ndarray, state: np.ndarray) -> np.ndarray:
        """``V' = V - Vd`` (eq. 20), shape (m,), m, from ``xi``, ``xi'`` and the filter states.

        :func:`robust_command` with ``a0 = 1`` and ``a1 = h = h' = Vd = 0``, which is ``V'`` itself.
        """
        p = self.order
        return np.array([
            robust_command(1.0, 0.0, self.mu, i, self.corrective, 0.0, 0.0, task_error[i], task_error_rate[i], 0.0,
                           state, i * p)
            for i in range(task_error.size)
        ])  # fmt: skip

    def evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: ReferenceSample, state: np.ndarray
    ) -> ControlEvaluation:
        arm = self.model.arm
        position, velocity, jacobian = task_state(self.model, q, qd)
        task_error = position - reference.position  # eq. 18
        task_error_rate = velocity - reference.velocity
        p = self.order
        outer = np.array([
            robust_command(
                self.a0[i], self.a1[i], self.mu, i, self.corrective, position[i], velocity[i], task_error[i],
                task_error_rate[i], reference.path[i], state, i * p,
            )
            for i in range(arm.n_task)
        ])  # fmt: skip
        voltages = nominal_inverse_dynamics(self.model, t, q, qd, jacobian, outer)  # eq. 11
        a_f, b_f = self._filter
        filter_states = state.reshape(arm.n_task, self.order)
        rate = filter_states @ a_f.T + task_error[:, None] * b_f[None, :]
        return ControlEvaluation(
            voltages=voltages, state_derivative=rate.ravel(), task_error=task_error,
            inner=InnerLoopState(t, q, qd, jacobian),
        )  # fmt: skip

    def corrective_arrays(self, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(mu (m, p + 2), A_d (p, p), B_d (p,), G_d (m, p))`` for ``period`` s: what :func:`filter_update` takes.

        ``G_d`` is back-calculation's zero-order-hold input (zeros unless that mode is active).
        """
        transition, filter_input = self._discrete_filter(period)
        m, p = self.model.arm.n_task, self.order
        windup_input = np.zeros((m, p))
        if self.anti_windup_active and self.anti_windup.mode == "back-calculation":
            windup_input = self._discrete_back_calculation(period)
        return self.mu, transition, filter_input, windup_input

    def sampled_update(self, state: np.ndarray, evaluation: ControlEvaluation, period: float) -> np.ndarray:
        arrays = self.corrective_arrays(period)
        return filter_step(arrays, state, evaluation.task_error, WINDUP_NONE, np.zeros(evaluation.task_error.size))

    @property
    def anti_windup_active(self) -> bool:
        return self.corrective and self.anti_windup.active

    @cached_property
    def _back_calculation(self) -> np.ndarray:
        """``K`` per axis, shape (m, p): back-calculation's gains (eigenvalues of ``A_f - K mu_f`` at ``-1 / T_t``)."""
        a_f, _ = self._filter
        p = self.order
        # an axis whose filter states do not enter V' (mu_0 .. mu_(p-1) all zero) cannot wind up: K = 0 there
        return np.array([
            back_calculation_gains(a_f, row[:p], self.anti_windup.tracking_time) if np.any(row[:p] != 0.0)
            else np.zeros(p)
            for row in self.mu
        ]).reshape(self.model.arm.n_task, p)  # fmt: skip

    def _discrete_back_calculation(self, period: float) -> np.ndarray:
        """``G_d`` per axis, shape (m, p): the zero-order-hold input matrix of ``-K e`` over ``period`` s."""
        key = ("back-calculation", period)
        cached = self._discrete_cache.get(key)
        if cached is None:
            import scipy.linalg

            a_f, _ = self._filter
            p = self.order
            gains = self._back_calculation
            cached = np.empty_like(gains)
            for axis in range(gains.shape[0]):
                block = np.zeros((p + 1, p + 1))
                block[:p, :p] = a_f
                block[:p, p] = -gains[axis]
                cached[axis] = scipy.linalg.expm(block * period)[:p, p]
            self._discrete_cache[key] = cached
        return cached

    def command_shortfall(self, evaluation: ControlEvaluation, applied: np.ndarray) -> np.ndarray:
        """``e = V'_s - V'_c``, shape (m,), m: the corrective command the applied voltages achieved, less the asked."""
        return task_acceleration_shortfall(self.model, evaluation.inner, evaluation.voltages, applied) / self.a0

    def _windup_update(
        self, state: np.ndarray, updated: np.ndarray, evaluation: ControlEvaluation, period: float,
        applied: np.ndarray,
    ) -> np.ndarray:  # fmt: skip
        shortfall = self.command_shortfall(evaluation, applied)
        windup = windup_code(self.anti_windup, self.anti_windup_active)
        return filter_step(self.corrective_arrays(period), state, evaluation.task_error, windup, shortfall)

    def _windup_rate(self, evaluation: ControlEvaluation, applied: np.ndarray) -> np.ndarray:
        rate = evaluation.state_derivative
        m, p = self.model.arm.n_task, self.order
        shortfall = self.command_shortfall(evaluation, applied)
        if self.anti_windup.mode == "back-calculation":
            return (rate.reshape(m, p) - self._back_calculation * shortfall[:, None]).ravel()
        limited = rate.reshape(m, p).copy()
        limited[holds(shortfall, -np.sum(self.mu[:, :p] * limited, axis=1))] = 0.0
        return limited.ravel()


# -- the search space of edrm tune: the closed-loop poles of Lambda - Psi mu (eq. 33), stable by construction ---------
def _pole_pairs(values: Mapping[str, float]) -> list[list[float]]:
    """The poles ``[[re, im], ...]`` (1/s), roots of ``(s + pole) prod_k (s² + 2 ζ_k ω_k s + ω_k²)``.

    ζ < 1 gives a complex pair, ζ ≥ 1 two real poles; every pole has a negative real part for ω, ζ, pole > 0.
    """
    poles: list[list[float]] = []
    if "pole" in values:
        poles.append([-float(values["pole"]), 0.0])
    k = 1
    while f"omega_{k}" in values:
        omega, zeta = float(values[f"omega_{k}"]), float(values[f"zeta_{k}"])
        if zeta < 1.0:
            imaginary = omega * np.sqrt(1.0 - zeta * zeta)
            poles += [[-zeta * omega, float(imaginary)], [-zeta * omega, -float(imaginary)]]
        else:
            spread = omega * np.sqrt(zeta * zeta - 1.0)
            poles += [[float(-zeta * omega - spread), 0.0], [float(-zeta * omega + spread), 0.0]]
        k += 1
    return poles


def _poles_to_changes(values: Mapping[str, float]) -> dict[str, Any]:
    return {"controller.gains": {"method": "place", "poles": _pole_pairs(values)}}


def _poles_of_scenario(scenario: ScenarioSections) -> dict[str, float]:
    """The scenario's design as (pole, ω_k, ζ_k) of the first task axis's ``Lambda - Psi mu``."""
    from edrm.control._uncertainty_model import closed_loop_matrix

    config = scenario.controller
    a0, a1 = (float(np.ravel(value)[0]) for value in (config.a0, config.a1))
    alpha = np.array(config.alpha, dtype=float)
    mu = np.atleast_2d(corrective_gains(config, np.array([a0]), np.array([a1]), alpha))[0]
    poles = np.linalg.eigvals(closed_loop_matrix(a0, a1, alpha, mu))
    pairs = sorted((p for p in poles if p.imag > 1e-9 * max(1.0, abs(p))), key=abs)
    reals = sorted((float(p.real) for p in poles if abs(p.imag) <= 1e-9 * max(1.0, abs(p))), key=abs)
    values: dict[str, float] = {}
    if len(poles) % 2:
        values["pole"] = -reals.pop(0)
    factors = [(abs(p), -p.real / abs(p)) for p in pairs]
    for first, second in zip(reals[0::2], reals[1::2], strict=True):  # two real poles: a factor with ζ >= 1
        omega = float(np.sqrt(abs(first * second)))
        factors.append((omega, -(first + second) / (2.0 * omega) if omega > 0 else 0.0))
    for k, (omega, zeta) in enumerate(sorted(factors), start=1):
        values[f"omega_{k}"], values[f"zeta_{k}"] = float(omega), float(zeta)
    return values


def search_space(scenario: ScenarioSections) -> SearchSpace:
    """What ``edrm tune`` searches for the paper's controller: the p + 2 poles of ``Lambda - Psi mu`` (eq. 33).

    They are the roots of ``(s + pole) prod_k (s² + 2 ζ_k ω_k s + ω_k²)`` (the real factor for odd p only), so every
    point of the space is a stable design, and the space holds every stable design with poles in its bounds. The
    same poles are placed for every task axis (``controller.gains.method = "place"``); ``alpha`` (the uncertainty
    model) and ``a0``, ``a1`` (the reference model) stay.

    Raises
    ------
    ConfigError
        With ``controller.corrective = false`` (μ = 0: nothing to tune).
    """
    if not scenario.controller.corrective:
        raise ConfigError(
            "controller.corrective: false switches the corrective term off (mu = 0), so the paper's controller has "
            "no gains to tune; set it to true"
        )
    degree = len(scenario.controller.alpha) + 2
    gains: list[TunedGain] = []
    if degree % 2:
        gains.append(TunedGain("pole", 1.0, 3000.0, "log", "1/s"))
    for k in range(1, degree // 2 + 1):
        gains += [TunedGain(f"omega_{k}", 5.0, 3000.0, "log", "rad/s"), TunedGain(f"zeta_{k}", 0.1, 5.0, "log")]
    return SearchSpace("proposed", tuple(gains), to_changes=_poles_to_changes, from_scenario=_poles_of_scenario)


def corrective_gains(config: Any, a0: np.ndarray, a1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """μ per task axis, shape (m, p + 2) or one row (p + 2,): given, or designed by ``controller.gains.method``."""
    gains = config.gains
    if gains.method == "given":
        rows = gains.mu
        if rows and isinstance(rows[0], list) and len({len(row) for row in rows}) > 1:
            raise ConfigError(
                f"controller.gains.mu: {[list(row) for row in rows]!r} is not allowed; its rows have different lengths "
                f"(one row of p + 2 = {alpha.size + 2} gains, or one such row per axis, is required)"
            )
        return np.array(rows, dtype=float)
    # the designs solve a Riccati equation / Ackermann's formula: extreme values can make them fail numerically
    # (a numerical warning on the way, e.g. an overflow, means the design cannot be trusted: it is an error too)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            if gains.method == "lqr":
                return np.array([
                    lqr_gains(a0[i], a1[i], alpha, state_weight=gains.q_diagonal, input_weight=gains.r_weight)
                    for i in range(a0.size)
                ])  # fmt: skip
            poles = [complex(re, im) for re, im in gains.poles]
            return np.array([place_gains(a0[i], a1[i], alpha, poles=poles) for i in range(a0.size)])
    except (np.linalg.LinAlgError, ValueError, ArithmeticError, RuntimeWarning) as error:
        if isinstance(error, ConfigError):
            raise
        if gains.method == "lqr":
            keys = "controller.gains.q_diagonal, controller.gains.r_weight"
            values = f"q_diagonal = {list(gains.q_diagonal)!r}, r_weight = {gains.r_weight!r}"
        else:
            keys, values = "controller.gains.poles", f"poles = {[list(pole) for pole in gains.poles]!r}"
        raise ConfigError(
            f"{keys}: {values} is not allowed: the {gains.method!r} design failed numerically ({error}); use "
            "weights or poles of moderate size (the paper's poles are of order 1e2 1/s)"
        ) from None


def build_controller(context: ControllerContext) -> TaskSpaceRobustController:
    """The paper's controller from ``[controller]``, μ given or designed (``controller.gains``).

    The registry's builder.
    """
    config = context.scenario.controller
    alpha = np.array(config.alpha, dtype=float)
    return TaskSpaceRobustController(
        model=context.nominal, a0=context.a0, a1=context.a1, alpha=alpha,
        mu=corrective_gains(config, context.a0, context.a1, alpha), corrective=config.corrective,
        anti_windup=context.anti_windup,
    )  # fmt: skip

"""Regressor-free adaptive sliding control: a Fourier series learns the lumped uncertainty (FAT)."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from edrm._validation import as_vector, require_positive
from edrm.control._anti_windup import (
    WINDUP_BACK_CALCULATION,
    WINDUP_CONDITIONAL,
    WINDUP_NONE,
    AntiWindup,
    InnerLoopState,
    holds,
    task_acceleration_shortfall,
)
from edrm.control._base import ControlEvaluation, Controller, OuterLoopSample, ReferenceSample, law_function
from edrm.control._inner_loop import nominal_inverse_dynamics, task_state
from edrm.control._search_space import SearchSpace, TunedGain
from edrm.errors import ConfigError
from edrm.models import ElectricallyDrivenArm

if TYPE_CHECKING:
    from edrm.control._registry import ControllerContext
    from edrm.control._scenario_view import ScenarioSections


_NAME = "controllers.fourier-adaptive"


# -- the law on one task axis, on its weights w_hat = state[start : start + 2N + 1] ([w_0, w_c1, w_s1, ...]): the
# one source of the law, which the readable class and both compiled cores call
@law_function
def fourier_estimate(state, start, harmonics, base_frequency, t):  # type: ignore[no-untyped-def]
    """``eta_hat = w_hat^T z(t)``, m/s^2, with ``z(t) = [1, cos(w0 t), sin(w0 t), ..., sin(N w0 t)]`` (``w0`` rad/s)."""
    estimate = state[start]
    for j in range(1, harmonics + 1):
        phase = base_frequency * t * j
        estimate += state[start + 2 * j - 1] * math.cos(phase) + state[start + 2 * j] * math.sin(phase)
    return estimate


@law_function
def fourier_command(  # type: ignore[no-untyped-def]
    surface_slope, gain, task_error, task_error_rate, reference_acceleration, estimate
):
    """The commanded ``v' = hd'' - lambda e' - k s - eta_hat`` with ``s = e' + lambda e``, m/s^2.

    ``lambda`` and ``k`` in 1/s, ``e`` (m), ``e'`` (m/s), ``hd''`` (m/s^2), ``eta_hat`` from :func:`fourier_estimate`.
    """
    sliding = task_error_rate + surface_slope * task_error
    return reference_acceleration - surface_slope * task_error_rate - gain * sliding - estimate


@law_function
def fourier_update(  # type: ignore[no-untyped-def]
    state, start, harmonics, base_frequency, t, surface_slope, gain, adaptation_rate, decay, factor, task_error,
    task_error_rate, windup, shortfall,
):  # fmt: skip
    """The weights one period on (in place): the exact solution of ``w_hat' = -sigma w_hat + gamma z(t) s``, held.

    ``decay = exp(-sigma T)``, ``factor = (1 - exp(-sigma T)) / sigma`` (s)
    (:meth:`FourierAdaptiveController.leakage_factors`), ``gamma`` the adaptation rate. ``windup`` (a ``WINDUP_*``
    code) with the ``shortfall`` (m/s^2) the drive's limits took from the command: back-calculation adapts on
    ``s - shortfall / k``; conditional holds the weights while their update takes the command further away.
    """
    sliding = task_error_rate + surface_slope * task_error
    drive = adaptation_rate * sliding
    if windup == WINDUP_CONDITIONAL and shortfall != 0.0:
        change = -(decay * state[start] + factor * drive - state[start])  # of the command, -delta(w_hat^T z)
        for j in range(1, harmonics + 1):
            phase = base_frequency * t * j
            cj, sj = math.cos(phase), math.sin(phase)
            old_c, old_s = state[start + 2 * j - 1], state[start + 2 * j]
            change -= (decay * old_c + factor * (drive * cj) - old_c) * cj
            change -= (decay * old_s + factor * (drive * sj) - old_s) * sj
        if change * shortfall < 0.0:
            return
    correction = 0.0
    if windup == WINDUP_BACK_CALCULATION:
        correction = adaptation_rate * (shortfall / gain)
    state[start] = decay * state[start] + factor * drive
    if windup == WINDUP_BACK_CALCULATION:
        state[start] -= factor * correction
    for j in range(1, harmonics + 1):
        phase = base_frequency * t * j
        cj, sj = math.cos(phase), math.sin(phase)
        state[start + 2 * j - 1] = decay * state[start + 2 * j - 1] + factor * (drive * cj)
        state[start + 2 * j] = decay * state[start + 2 * j] + factor * (drive * sj)
        if windup == WINDUP_BACK_CALCULATION:
            state[start + 2 * j - 1] -= factor * (correction * cj)
            state[start + 2 * j] -= factor * (correction * sj)


@dataclass(frozen=True, kw_only=True, eq=False)
class FourierAdaptiveController(Controller):
    """Nominal task-space inverse dynamics + sliding outer loop + Fourier-series uncertainty estimate.

    The function approximation technique (FAT) of Huang and co-workers: the lumped uncertainty is
    an unknown function of time that is expanded in a known basis with unknown, slowly adapted
    weights, so no regressor of the robot's dynamics is needed.

    Inner loop (eq. 11) on the nominal model, as for every controller here: ``u = J^T (Mhat v' + Hhat)``,
    so that per task axis ``h'' = v' + eta`` (eq. 12-13). Per axis, with ``e = h - hd`` (eq. 18)::

        eta(t) ~ w^T z(t),  z(t) = [1, cos(w0 t), sin(w0 t), ..., cos(N w0 t), sin(N w0 t)]  (2N + 1 terms)
        s      = e' + lambda e                                   (sliding variable)
        v'     = hd'' - lambda e' - k s - w_hat^T z(t)           (control)
        w_hat' = gamma z(t) s - sigma w_hat                      (adaptation, with leakage)

    Derivation. With the control, ``s' = e'' + lambda e' = v' + eta - hd'' + lambda e'
    = -k s + eta - w_hat^T z``. If ``eta = w^T z`` exactly (constant ``w``), then with
    ``w_tilde = w - w_hat`` this is ``s' = -k s + w_tilde^T z``. Take
    ``V = s^2 / 2 + w_tilde^T w_tilde / (2 gamma)``; then
    ``V' = -k s^2 + w_tilde^T (z s - w_hat' / gamma)`` and the law ``w_hat' = gamma z s`` cancels
    the indefinite term: ``V' = -k s^2 <= 0``, so ``s`` and ``w_hat`` are bounded and (Barbalat)
    ``s -> 0``, hence ``e -> 0`` (``e' = -lambda e + s``). With an approximation error
    ``eta = w^T z + epsilon`` the pure integrator can drift; the sigma modification
    (Ioannou and Kokotovic's leakage) adds ``-sigma w_hat``, which gives
    ``V' = -k s^2 + s epsilon + (sigma / gamma) w_tilde^T w_hat
    <= -k s^2 / 2 + epsilon^2 / (2 k) - (sigma / (2 gamma)) (|w_tilde|^2 - |w|^2)``
    (using ``w_tilde^T w_hat = w_tilde^T w - |w_tilde|^2``): ``s`` and ``w_hat`` are uniformly ultimately bounded,
    at the price of a small residual bias in ``w_hat`` (``sigma = 0`` recovers the ideal law).

    References: A.-C. Huang and M.-C. Chien (2010), *Adaptive Control of Robot Manipulators: A
    Unified Regressor-Free Approach*, World Scientific (the FAT, its Fourier basis and the
    Lyapunov design, chapters on FAT-based adaptive sliding control); A.-C. Huang and Y.-S. Kuo
    (2001), "Sliding control of non-linear systems containing time-varying uncertainties with
    unknown bounds", Int. J. Control 74(3) (the sliding law with a function-approximated,
    time-varying uncertainty); H. Khorashadizadeh and M. M. Fateh (2015), "Uncertainty estimation
    in robust tracking control of robot manipulators using the Fourier series expansion",
    Robotica (a Fourier-series estimate of the lumped uncertainty of an electrically driven
    manipulator on top of a nominal model). This class follows their structure in the paper's
    task-space, voltage-input setting; the per-axis decoupled form is ours.

    Assumptions: ``J`` square and non-singular (Assumption 1); per axis ``eta`` is, along the
    closed-loop trajectory, a bounded function of time that a truncated Fourier series of base
    frequency ``w0`` approximates well (for the paper's circle the steady-state ``eta`` is periodic
    with ``w0 = pi`` rad/s, so a small ``N`` suffices; the start-up transient and the harmonics
    above ``N`` are the approximation error the leakage and ``k`` handle). The derivation treats
    ``eta`` as independent of ``v'``; with an inexact ``Mhat`` it is not (``h'' = M^-1 Mhat v' +
    ...``), which is harmless while ``M^-1 Mhat`` stays near a positive multiple of the identity
    (0.7 I for the paper preset), since that only scales the loop gains.

    Tuning (the defaults). A small grid on the ``paper`` preset (10 s circle, 1 kHz zero-order
    hold; about 40 runs): ``lambda = k`` in {60, 100, 150, 200, 300} 1/s, ``gamma`` in
    {0, 1e3, 3e3, 1e4, 1.5e4, 2e4, 3e4, 5e4, 1e5}, ``N`` in {1, 2, 3, 5, 8}, ``sigma`` in
    {0, 0.01, 0.1, 1} 1/s. What they trade off:

    * ``lambda``, ``k``: the error falls roughly as ``1 / (lambda k)`` and, in this noise-free
      simulation, with no visible voltage cost up to 300 1/s (rms 1.7e-6 m there). They are capped
      at 200 1/s so that the error poles (``s^2 + 0.7 (lambda + k) s + 0.7 lambda k`` with the
      preset's ``M^-1 Mhat ~ 0.7 I``: ``-140 +/- 93j``, ``|s| = 168`` rad/s) are no faster than the
      paper's controller's (``|s| ~ 208`` rad/s): a stiffer loop would buy accuracy from bandwidth,
      not from the uncertainty estimate, and would amplify measurement noise on a real arm.
    * ``gamma`` and ``N``: the adaptation loop's gain is about ``gamma (N + 1)`` (``|z|^2 = N + 1``).
      Up to about 1e5 1/s^2 more of it learns faster (``lambda = k = 200``, ``N = 3``: rms 7.0e-6 m at
      ``gamma = 1e4``, 4.7e-6 m at 1.5e4, 4.0e-6 at 2e4, 3.2e-6 at 3e4); at a loop gain of about 1.2e5
      the voltages start to ring (total variation 227 -> 250 V),
      and at 1.5e5 - 1.8e5 the sampled loop rings hard or diverges. The defaults,
      ``gamma = 1.5e4``, ``N = 3`` (gain 6e4), keep a factor 2 from that edge. ``N`` beyond 2-3
      changes little: the steady-state ``eta`` of the circle is dominated by its low harmonics.
    * ``sigma``: 0.1 1/s lowers the late peak of ``|w_hat|`` (``gamma = 3e4``: 9.4 against 12.3 for
      ``sigma = 0``) at no cost in accuracy; ``sigma = 1`` biases the estimate and gives back part
      of the late accuracy (rms over the last 5 s 1.3e-6 against 0.7e-6 m).

    With the defaults on ``paper``: rms error 4.7e-6 m, peak voltage 24.5 V, voltage total
    variation 227 V; with ``gamma = 0`` (same sliding loop, no adaptation) 1.4e-4 m.

    Parameters
    ----------
    model : ElectricallyDrivenArm
        The nominal (controller-side, quasi-static) model: the hats of eq. (11).
    surface_slope : array_like, shape (m,)
        ``lambda``, 1/s (> 0): the sliding surface ``s = e' + lambda e``.
    gain : array_like, shape (m,)
        ``k``, 1/s (> 0): the reaching gain on ``s``.
    adaptation_rate : array_like, shape (m,)
        ``gamma``, 1/s^2 (>= 0; ``w_hat`` is in m/s^2, ``s`` in m/s); 0 switches the adaptation
        off (``w_hat`` stays at its initial value, zero).
    leakage : array_like, shape (m,)
        ``sigma``, 1/s (>= 0): sigma modification of the adaptation law.
    harmonics : int
        ``N`` (>= 1): number of harmonics; the basis has ``2N + 1`` terms.
    base_frequency : float
        ``w0``, rad/s (> 0): the fundamental of the basis; default pi rad/s, the paper path's
        angular rate (one turn in 2 s, eq. 40).
    anti_windup : AntiWindup
        While the drive saturates, the shortfall ``d = v'_s - v'_c = J Dbar_hat^-1 (u_s - u_c)`` (m/s^2)
        drives ``s`` as a disturbance would (``s' = -k s + ... + d``). Back-calculation adapts on ``s - d / k``,
        ``s`` less the part the shortfall causes in steady state, so that the weights do not learn the limit
        as uncertainty; conditional integration holds an axis's weights while their update would take the
        command further from what was achieved.

    Notes
    -----
    State: ``w_hat`` per axis, shape (m, 2N + 1) flattened row by row (axis-major), units m/s^2,
    zero at ``t = 0``. In sampled-data operation :meth:`sampled_update` integrates the adaptation
    law exactly over the period with ``z`` and ``s`` held at their sampled values (zero-order
    hold of the law's input): ``w_hat+ = exp(-sigma T) w_hat + (1 - exp(-sigma T)) / sigma * gamma z s``
    (``T gamma z s`` for ``sigma = 0``), which is forward Euler when ``sigma = 0``.
    """

    model: ElectricallyDrivenArm
    surface_slope: np.ndarray = 200.0  # type: ignore[assignment]  # a scalar default: __post_init__ stores it as a vector
    gain: np.ndarray = 200.0  # type: ignore[assignment]  # a scalar default: __post_init__ stores it as a vector
    adaptation_rate: np.ndarray = 1.5e4  # type: ignore[assignment]  # a scalar default: __post_init__ stores it as a vector
    leakage: np.ndarray = 0.1  # type: ignore[assignment]  # a scalar default: __post_init__ stores it as a vector
    harmonics: int = 3
    base_frequency: float = math.pi
    anti_windup: AntiWindup = field(default_factory=AntiWindup)
    _size: int = field(default=0, repr=False)

    def __post_init__(self) -> None:
        m = self.model.arm.n_task
        for name in ("surface_slope", "gain"):
            object.__setattr__(self, name, as_vector(f"{_NAME}.{name}", getattr(self, name), m, positive=True))
        for name in ("adaptation_rate", "leakage"):
            object.__setattr__(self, name, as_vector(f"{_NAME}.{name}", getattr(self, name), m, non_negative=True))
        harmonics = self.harmonics
        if isinstance(harmonics, bool) or not isinstance(harmonics, numbers.Integral) or harmonics < 1:
            raise ConfigError(f"{_NAME}.harmonics: {harmonics!r} is not allowed; an integer >= 1 is required")
        object.__setattr__(self, "harmonics", int(harmonics))
        object.__setattr__(self, "base_frequency", require_positive(f"{_NAME}.base_frequency", self.base_frequency))
        object.__setattr__(self, "_size", m)

    @property
    def n_basis(self) -> int:
        """``2N + 1``, the number of basis functions per axis."""
        return 2 * self.harmonics + 1

    @property
    def n_states(self) -> int:
        return self._size * self.n_basis

    def basis(self, t: float) -> np.ndarray:
        """``z(t) = [1, cos(w0 t), sin(w0 t), ..., cos(N w0 t), sin(N w0 t)]``, shape (2N + 1,)."""
        phases = self.base_frequency * t * np.arange(1, self.harmonics + 1)
        z = np.empty(self.n_basis)
        z[0] = 1.0
        z[1::2] = np.cos(phases)
        z[2::2] = np.sin(phases)
        return z

    def uncertainty_estimate(self, t: float, state: np.ndarray) -> np.ndarray:
        """``eta_hat = w_hat^T z(t)`` per axis (:func:`fourier_estimate`), shape (m,), m/s^2."""
        n_basis = self.n_basis
        return np.array([
            fourier_estimate(state, i * n_basis, self.harmonics, self.base_frequency, t) for i in range(self._size)
        ])  # fmt: skip

    def evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: ReferenceSample, state: np.ndarray
    ) -> ControlEvaluation:
        position, velocity, jacobian = task_state(self.model, q, qd)
        error = position - reference.position  # eq. 18
        error_rate = velocity - reference.velocity
        acceleration = reference.acceleration
        if acceleration is None:
            raise ConfigError(
                "reference.acceleration: None is not allowed; FourierAdaptiveController needs hd'' (m/s^2): "
                "give it in the ReferenceSample (the simulator does)"
            )
        estimate = self.uncertainty_estimate(t, state)
        command = np.array([
            fourier_command(
                self.surface_slope[i], self.gain[i], error[i], error_rate[i], acceleration[i], estimate[i]
            )
            for i in range(self._size)
        ])  # fmt: skip
        voltages = nominal_inverse_dynamics(self.model, t, q, qd, jacobian, command)  # eq. 11
        sliding = error_rate + self.surface_slope * error  # s = e' + lambda e
        weights = state.reshape(self._size, self.n_basis)
        drive = self.adaptation_rate[:, None] * sliding[:, None] * self.basis(t)[None, :]
        rate = drive - self.leakage[:, None] * weights
        return ControlEvaluation(
            voltages=voltages, state_derivative=rate.ravel(), task_error=error,
            inner=InnerLoopState(t, q, qd, jacobian), outer=OuterLoopSample(t, position, error_rate, command),
        )  # fmt: skip

    def _adapted(
        self, state: np.ndarray, evaluation: ControlEvaluation, period: float, windup: int, shortfall: np.ndarray
    ) -> np.ndarray:
        """The weights one period on (:func:`fourier_update` per axis)."""
        outer = evaluation.outer
        assert outer is not None  # evaluate fills it
        decay, factor = self.leakage_factors(period)
        following = np.array(state, dtype=float)
        for i in range(self._size):
            fourier_update(
                following, i * self.n_basis, self.harmonics, self.base_frequency, outer.t, self.surface_slope[i],
                self.gain[i], self.adaptation_rate[i], decay[i], factor[i], evaluation.task_error[i],
                outer.task_error_rate[i], windup, shortfall[i],
            )  # fmt: skip
        return following

    def _shortfall_drive(self, evaluation: ControlEvaluation, applied: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The shortfall ``d = v'_s - v'_c`` (m,) and back-calculation's change of the drive, ``-gamma z d / k``."""
        shortfall = task_acceleration_shortfall(self.model, evaluation.inner, evaluation.voltages, applied)
        assert evaluation.inner is not None  # else the line above raised, saying why
        z = self.basis(evaluation.inner.t)
        return shortfall, -self.adaptation_rate[:, None] * (shortfall / self.gain)[:, None] * z[None, :]

    def _windup_update(
        self, state: np.ndarray, updated: np.ndarray, evaluation: ControlEvaluation, period: float,
        applied: np.ndarray,
    ) -> np.ndarray:  # fmt: skip
        shortfall = task_acceleration_shortfall(self.model, evaluation.inner, evaluation.voltages, applied)
        mode = WINDUP_BACK_CALCULATION if self.anti_windup.mode == "back-calculation" else WINDUP_CONDITIONAL
        return self._adapted(state, evaluation, period, mode, shortfall)

    def _windup_rate(self, evaluation: ControlEvaluation, applied: np.ndarray) -> np.ndarray:
        rate = evaluation.state_derivative.reshape(self._size, self.n_basis)
        shortfall, change = self._shortfall_drive(evaluation, applied)
        if self.anti_windup.mode == "back-calculation":
            return (rate + change).ravel()
        assert evaluation.inner is not None
        limited = rate.copy()
        limited[holds(shortfall, -(rate @ self.basis(evaluation.inner.t)))] = 0.0
        return limited.ravel()

    def leakage_factors(self, period: float) -> tuple[np.ndarray, np.ndarray]:
        """``exp(-sigma T)`` and ``(1 - exp(-sigma T)) / sigma`` (s) per axis, shapes (m,), for ``T = period`` s.

        The exact solution of ``w' = -sigma w + d`` over T with ``d`` held is ``decay w + factor d``; the factor
        is written with expm1, so that ``sigma -> 0`` gives T.
        """
        sigma = self.leakage
        decay = np.exp(-sigma * period)
        with np.errstate(invalid="ignore", divide="ignore"):
            factor = np.where(sigma > 0.0, -np.expm1(-sigma * period) / np.where(sigma > 0.0, sigma, 1.0), period)
        return decay, factor

    def sampled_update(self, state: np.ndarray, evaluation: ControlEvaluation, period: float) -> np.ndarray:
        """Exact solution of ``w_hat' = -sigma w_hat + gamma z s`` over ``period`` s, ``gamma z s`` held."""
        return self._adapted(state, evaluation, period, WINDUP_NONE, np.zeros(self._size))


#: What ``edrm tune`` searches for fourier-adaptive: its four continuous gains on log scales (the number of harmonics
#: and the base frequency describe the path, and stay).
SEARCH_SPACE = SearchSpace(
    "fourier-adaptive",
    (
        TunedGain("surface_slope", 10.0, 2000.0, "log", "1/s", key=f"{_NAME}.surface_slope"),
        TunedGain("gain", 1.0, 5000.0, "log", "1/s", key=f"{_NAME}.gain"),
        TunedGain("adaptation_rate", 10.0, 1e6, "log", key=f"{_NAME}.adaptation_rate"),
        TunedGain("leakage", 1e-3, 100.0, "log", "1/s", key=f"{_NAME}.leakage"),
    ),
)


def build_controller(context: ControllerContext) -> FourierAdaptiveController:
    """The Fourier-series adaptive controller with ``[controllers.fourier-adaptive]`` (the registry's builder)."""
    fourier = context.scenario.controllers.fourier_adaptive
    return FourierAdaptiveController(
        model=context.nominal,
        surface_slope=fourier.surface_slope,  # scalar or list: __post_init__ makes it a vector
        gain=fourier.gain,  # scalar or list: __post_init__ makes it a vector
        adaptation_rate=fourier.adaptation_rate,  # scalar or list: __post_init__ makes it a vector
        leakage=fourier.leakage,  # scalar or list: __post_init__ makes it a vector
        harmonics=fourier.harmonics,
        base_frequency=fourier.base_frequency,
        anti_windup=context.anti_windup,
    )


def search_space(scenario: ScenarioSections) -> SearchSpace:
    """:data:`SEARCH_SPACE`, whatever the scenario."""
    return SEARCH_SPACE

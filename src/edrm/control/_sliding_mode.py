"""Sliding-mode (variable-structure) task-space control with an explicit uncertainty bound: a baseline."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from edrm._validation import as_vector
from edrm.control._base import ControlEvaluation, Controller, ReferenceSample, law_function
from edrm.control._inner_loop import nominal_inverse_dynamics, task_state
from edrm.control._search_space import SearchSpace, TunedGain
from edrm.models import ElectricallyDrivenArm

if TYPE_CHECKING:
    from edrm.control._registry import ControllerContext
    from edrm.control._scenario_view import ScenarioSections


#: Tuned defaults of the switching version (config name ``smc``, ``boundary_layer = None``), per task
#: axis. See :class:`SlidingModeController` for how they were tuned.
SMC_DEFAULTS: dict = {"surface_slope": 200.0, "bound": 20.0, "linear_gain": 0.0, "boundary_layer": None}

#: Tuned defaults of the boundary-layer version (config name ``smc-boundary-layer``), per task axis.
SMC_BOUNDARY_LAYER_DEFAULTS: dict = {"surface_slope": 200.0, "bound": 20.0, "linear_gain": 0.0, "boundary_layer": 0.02}


@law_function
def sliding_mode_command(  # type: ignore[no-untyped-def]
    surface_slope, bound, linear_gain, boundary_layer, task_error, task_error_rate, reference_acceleration
):
    """The sliding-mode outer loop on one task axis: the commanded ``v' = hd'' - lambda e' - k_s s - K sw(s)``, m/s^2.

    ``s = e' + lambda e`` from ``e = h - hd`` (m) and ``e'`` (m/s); ``sw(s) = sat(s / phi)`` for a boundary layer
    ``phi > 0`` (m/s), ``sgn(s)`` for ``phi = 0``. Gains: ``lambda`` (1/s), ``K`` (m/s^2), ``k_s`` (1/s);
    ``hd''`` in m/s^2. The one source of the law: the readable class and both compiled cores call it.
    """
    sliding = task_error_rate + surface_slope * task_error
    if boundary_layer > 0.0:
        switch = min(max(sliding / boundary_layer, -1.0), 1.0)
    else:
        switch = 1.0 if sliding > 0.0 else (-1.0 if sliding < 0.0 else 0.0)
    return reference_acceleration - surface_slope * task_error_rate - linear_gain * sliding - bound * switch


@dataclass(frozen=True, kw_only=True, eq=False)
class SlidingModeController(Controller):
    """Nominal task-space inverse dynamics + a sliding-mode outer loop with a known uncertainty bound.

    The design the paper argues against: robustness bought with a switching gain ``K`` that must
    exceed an *a priori* bound on the lumped uncertainty ``eta`` (eq. 12-13), which is conservative
    when the bound is generous and loses its guarantee when it is not, and which chatters in the
    voltages unless the switch is smoothed by a boundary layer (that again gives up exactness).

    Inner loop (eq. 11) on the nominal model, exactly as in the paper's controller:
    ``u = Dbar_hat J^-1 (v' - J' q') + Cbar_hat``, so that ``h'' = v' + eta`` (eq. 12).

    Outer loop, per task axis (Slotine & Li 1991, chapter 7; Utkin 1977)::

        e = h - hd,   s = e' + lambda e                                    (sliding variable)
        v' = hd'' - lambda e' - k_s s - K sgn(s)                            (switching version)
        v' = hd'' - lambda e' - k_s s - K sat(s / phi)                      (boundary layer, section 7.2)

    With ``h'' = v' + eta`` this gives ``s' = -k_s s - K sgn(s) + eta``: if ``K >= |eta| + gamma``
    (``gamma > 0``) then ``s s' <= -gamma |s|`` (the sliding condition), ``s`` reaches zero in finite
    time and stays there, and on ``s = 0`` the error decays as ``e' = -lambda e`` whatever ``eta`` is
    (invariance). With the boundary layer, ``s`` is only driven into ``|s| <= phi`` and, inside it,
    ``s`` is a first-order low-pass of ``eta`` with corner ``k_s + K / phi``, so
    ``|e| <~ phi / lambda`` in steady state.

    Parameters
    ----------
    model : ElectricallyDrivenArm
        The nominal (controller-side, quasi-static) model: the hats of eq. (11).
    surface_slope : array_like, scalar or shape (m,)
        ``lambda > 0``, 1/s: slope of the sliding surface (bandwidth of the error on the surface).
    bound : array_like, scalar or shape (m,)
        ``K >= 0``, m/s^2: the switching gain, i.e. the assumed upper bound on ``|eta|`` per axis
        (plus margin).
    linear_gain : array_like, scalar or shape (m,)
        ``k_s >= 0``, 1/s: an optional proportional term on ``s`` (default 0).
    boundary_layer : array_like, scalar or shape (m,), or None
        ``phi > 0``, m/s: the boundary-layer thickness; None (default) uses ``sgn(s)``.

    Notes
    -----
    Assumptions: the task Jacobian is square and non-singular along the motion (Assumption 1 of the
    paper), the task position and velocity are measured (``h'`` from ``J q'``), and ``|eta_i| <= K_i``
    along the motion (the guarantee is void otherwise). In the 1 kHz sampled-data mode with zero-order
    hold, the switching version cannot slide ideally: ``s`` crosses the surface at every sample
    or so and stays in a band of order ``(K + |eta|) T`` (a "quasi-sliding mode"), and the voltages
    switch between two levels differing by about ``2 K`` times the nominal inertia mapping.
    There are no controller states.

    Tuning (on the ``paper`` preset, 10 s, 1 kHz, nominal = 0.7 x true; 45 runs in all). The
    lumped uncertainty, estimated from runs as ``eta_k = (h'_(k+1) - h'_k) / T - v'_k``, peaks at about
    6.6 / 5.9 m/s^2 (x / y, rms 4.4 / 3.4) after the first 0.5 s under the boundary-layer controller and
    at about 11.8 m/s^2 under the switching one (with ``Dbar_hat = 0.7 Dbar`` exactly, eta contains
    ``-0.3 v'``, so the switch feeds it), 17.6 m/s^2 in the start-up. A grid ``K`` in {5, 10, 15, 20,
    30, 50} m/s^2 x ``lambda`` in {20, 40, 80, 160} 1/s (then ``lambda`` up to 640 and ``k_s`` in
    {0, 10, 20, 40, 100} 1/s) showed, for the switching version: ``K <= 10`` loses the sliding mode
    (max error 1.2e-3 m at ``K = 10``, 2.3e-3 m at ``K = 5``); for ``K >= 15`` the rms error is almost
    independent of ``K`` and falls like ``1 / lambda`` (the quasi-sliding band in ``s`` is set by the
    sampling), while the voltage total variation grows like ``K`` (about 1.2e4 V per m/s^2 over 10 s)
    and hardly depends on ``lambda``; ``k_s`` changed neither measurably and defaults to 0.
    Defaults: ``K = 20 m/s^2``, the "generous" bound (above every |eta| observed, about 1.7 x the
    steady-state peak), and ``lambda = 200 1/s``, a fifth of the 1 kHz sampling rate (Slotine & Li's
    rule of thumb in chapter 7 for how far sampling allows ``lambda`` to go; larger ``lambda`` is
    still a little more accurate, 1.1e-5 m rms at 640 1/s, but the surface's bandwidth then
    approaches the sampling rate). For the boundary layer, ``phi`` in {0.012, 0.02, 0.05, 0.1, 0.2,
    0.5} m/s at ``lambda`` in {100, 200}: the total variation is about 222 V for all of them and the
    rms error grows like ``phi`` (``|e| <~ |eta| phi / (K lambda)``); inside the layer the sampled
    ``s``-loop has the pole ``z = 1 - K T / phi``, so ``phi = K T = 0.02 m/s`` is the thinnest layer
    whose ``s``-loop is not oscillatory (deadbeat), and ``phi < K T / 2`` switches again. Thinner
    (0.012) was slightly more accurate (1.7e-5 m rms) but with the sampled loop near its stability
    limit. Results on ``paper`` (10 s): switching, rms error 2.5e-5 m, max 6.5e-5 m, peak 25.8 V,
    total variation 2.4e5 V; boundary layer, 2.8e-5 m, 7.2e-5 m, 22.5 V, 222 V (the proposed
    controller: 1.49e-5 m, 24.4 V, 227 V). With ``K = 2 m/s^2`` (under the bound) the switching
    version's rms error is 8.2e-3 m.

    References
    ----------
    J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, Prentice Hall, 1991, chapter 7
    (sliding control; the boundary layer in section 7.2).
    V. I. Utkin, "Variable structure systems with sliding modes", *IEEE Transactions on Automatic
    Control*, 22(2), 1977, pp. 212-222 (the switching law and the sliding mode).
    """

    model: ElectricallyDrivenArm
    surface_slope: np.ndarray
    bound: np.ndarray
    linear_gain: np.ndarray = 0.0  # type: ignore[assignment]  # a scalar default: __post_init__ stores it as a vector
    boundary_layer: np.ndarray | None = None

    def __post_init__(self) -> None:
        m = self.model.arm.n_task
        object.__setattr__(
            self, "surface_slope", as_vector("controller.surface_slope", self.surface_slope, m, positive=True)
        )
        object.__setattr__(self, "bound", as_vector("controller.bound", self.bound, m, non_negative=True))
        object.__setattr__(
            self, "linear_gain", as_vector("controller.linear_gain", self.linear_gain, m, non_negative=True)
        )
        if self.boundary_layer is not None:
            object.__setattr__(
                self, "boundary_layer", as_vector("controller.boundary_layer", self.boundary_layer, m, positive=True)
            )

    @property
    def n_states(self) -> int:
        return 0

    def evaluate(
        self, t: float, q: np.ndarray, qd: np.ndarray, reference: ReferenceSample, state: np.ndarray
    ) -> ControlEvaluation:
        position, velocity, jacobian = task_state(self.model, q, qd)
        task_error = position - reference.position  # eq. 18
        task_error_rate = velocity - reference.velocity
        acceleration = reference.acceleration
        if acceleration is None:
            from edrm.errors import ConfigError

            raise ConfigError(
                "reference.acceleration: None is not allowed; SlidingModeController needs hd'' (m/s^2): give it in the "
                "ReferenceSample (the simulator does)"
            )
        layer = np.zeros(task_error.size) if self.boundary_layer is None else self.boundary_layer
        command = np.array([
            sliding_mode_command(
                self.surface_slope[i], self.bound[i], self.linear_gain[i], layer[i], task_error[i], task_error_rate[i],
                acceleration[i],
            )
            for i in range(task_error.size)
        ])  # fmt: skip
        voltages = nominal_inverse_dynamics(self.model, t, q, qd, jacobian, command)  # eq. 11
        return ControlEvaluation(voltages=voltages, state_derivative=np.zeros(0), task_error=task_error)


def _sliding_mode_gains(section: str) -> tuple[TunedGain, ...]:
    return (
        TunedGain("surface_slope", 10.0, 2000.0, "log", "1/s", key=f"controllers.{section}.surface_slope"),
        TunedGain("bound", 0.1, 1000.0, "log", "m/s²", key=f"controllers.{section}.bound"),
        TunedGain("linear_gain", 0.0, 500.0, "linear", "1/s", key=f"controllers.{section}.linear_gain"),
    )


#: What ``edrm tune`` searches for smc: slope, bound and linear gain, one value for every task axis.
SMC_SEARCH_SPACE = SearchSpace("smc", _sliding_mode_gains("smc"))
#: What ``edrm tune`` searches for smc-boundary-layer: smc's gains and the layer's width.
SMC_BOUNDARY_LAYER_SEARCH_SPACE = SearchSpace(
    "smc-boundary-layer",
    (
        *_sliding_mode_gains("smc-boundary-layer"),
        TunedGain("boundary_layer", 1e-4, 1.0, "log", "m/s", key="controllers.smc-boundary-layer.boundary_layer"),
    ),
)


def _plain(value: object) -> object:
    """A scenario value as plain Python (lists, not frozen lists), so that messages show it as written."""
    return list(value) if isinstance(value, list) else value


def _build(context: ControllerContext, config: Any) -> SlidingModeController:
    return SlidingModeController(
        model=context.nominal,
        surface_slope=_plain(config.surface_slope),  # type: ignore[arg-type]  # scalar or list: __post_init__ makes it a vector
        bound=_plain(config.bound),  # type: ignore[arg-type]  # scalar or list: __post_init__ makes it a vector
        linear_gain=config.linear_gain,  # scalar or list: __post_init__ makes it a vector
        boundary_layer=getattr(config, "boundary_layer", None),
    )


def build_smc(context: ControllerContext) -> SlidingModeController:
    """SMC with sgn(s) and the gains of ``[controllers.smc]`` (the registry's builder)."""
    return _build(context, context.scenario.controllers.smc)


def build_smc_boundary_layer(context: ControllerContext) -> SlidingModeController:
    """SMC with sat(s/φ) and the gains of ``[controllers.smc-boundary-layer]`` (the registry's builder)."""
    return _build(context, context.scenario.controllers.smc_boundary_layer)


def smc_search_space(scenario: ScenarioSections) -> SearchSpace:
    """:data:`SMC_SEARCH_SPACE`, whatever the scenario."""
    return SMC_SEARCH_SPACE


def smc_boundary_layer_search_space(scenario: ScenarioSections) -> SearchSpace:
    """:data:`SMC_BOUNDARY_LAYER_SEARCH_SPACE`, whatever the scenario."""
    return SMC_BOUNDARY_LAYER_SEARCH_SPACE

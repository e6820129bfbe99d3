"""Simulation: RK4, the sampled-data closed-loop simulator and its logged result."""

from edrm.simulation._options import SimulationOptions
from edrm.simulation._result import TIMESERIES_HEADER, SimulationResult
from edrm.simulation._rk4 import rk4_integrate, rk4_step
from edrm.simulation._simulator import simulate_closed_loop

__all__ = [
    "TIMESERIES_HEADER",
    "SimulationOptions",
    "SimulationResult",
    "rk4_integrate",
    "rk4_step",
    "simulate_closed_loop",
]

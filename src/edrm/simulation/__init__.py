"""Simulation: RK4, the sampled-data closed-loop simulator and its logged result (imported on first use, PEP 562).

The compiled core (``_kernels``, numba) is imported by the simulator when a run uses it.
"""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_options": ["SimulationOptions"],
        "_result": ["TIMESERIES_HEADER", "SimulationResult", "timeseries_header"],
        "_rk4": ["rk4_integrate", "rk4_step"],
        "_simulator": ["simulate_closed_loop"],
    },
)

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.simulation._options import SimulationOptions
    from edrm.simulation._result import TIMESERIES_HEADER, SimulationResult, timeseries_header
    from edrm.simulation._rk4 import rk4_integrate, rk4_step
    from edrm.simulation._simulator import simulate_closed_loop

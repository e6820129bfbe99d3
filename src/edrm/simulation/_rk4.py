"""``edrm.simulation.rk4_step`` and ``rk4_integrate``: the classical RK4 of :mod:`edrm._rk4`, exported here.

The integrator lives below the plant engines (``edrm.plants`` steps the true plant with it), which must not import
this package.
"""

from edrm._rk4 import rk4_integrate, rk4_step

__all__ = ["rk4_integrate", "rk4_step"]

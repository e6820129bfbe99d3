"""Benchmark: every simulation path on the paper scenario, measured side by side (imported on first use)."""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_bench": ["machine_description", "run_benchmark"],
        "_closed_loop_ode": ["closed_loop_rhs", "solve_ivp_closed_loop"],
        "_sweep_overhead": ["run_sweep_benchmark"],
    },
)

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.benchmark._bench import machine_description, run_benchmark
    from edrm.benchmark._closed_loop_ode import closed_loop_rhs, solve_ivp_closed_loop
    from edrm.benchmark._sweep_overhead import run_sweep_benchmark

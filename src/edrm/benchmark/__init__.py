"""Benchmark: every simulation path on the paper scenario, measured side by side."""

from edrm.benchmark._bench import run_benchmark
from edrm.benchmark._closed_loop_ode import closed_loop_rhs, solve_ivp_closed_loop

__all__ = ["closed_loop_rhs", "run_benchmark", "solve_ivp_closed_loop"]

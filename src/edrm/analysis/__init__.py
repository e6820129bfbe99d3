"""Analysis: metrics, closed-loop stability (eq. 33-37) and the power balance."""

from edrm.analysis._closed_loop import AxisAnalysis, analyze_axis, analyze_controller
from edrm.analysis._energy import PowerBalance, power_balance
from edrm.analysis._metrics import METRIC_KEYS, Metrics, compute_metrics

__all__ = [
    "METRIC_KEYS",
    "AxisAnalysis",
    "Metrics",
    "PowerBalance",
    "analyze_axis",
    "analyze_controller",
    "compute_metrics",
    "power_balance",
]

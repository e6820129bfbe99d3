"""Analysis: metrics, closed-loop stability (eq. 33-37) and the power balance (imported on first use, PEP 562)."""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_closed_loop": ["AxisAnalysis", "analyze_axis", "analyze_controller"],
        "_energy": ["PowerBalance", "power_balance"],
        "_metrics": ["METRIC_KEYS", "METRIC_LABELS", "Metrics", "compute_metrics"],
        "_warnings": ["result_warnings"],
    },
)

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.analysis._closed_loop import AxisAnalysis, analyze_axis, analyze_controller
    from edrm.analysis._energy import PowerBalance, power_balance
    from edrm.analysis._metrics import METRIC_KEYS, METRIC_LABELS, Metrics, compute_metrics
    from edrm.analysis._warnings import result_warnings

"""Control: the reference model, the uncertainty model and the paper's controller (eq. 11-33)."""

from edrm.control._base import ControlEvaluation, Controller, ReferenceSample
from edrm.control._adrc import ActiveDisturbanceRejectionController
from edrm.control._fourier_adaptive import FourierAdaptiveController
from edrm.control._inverse_dynamics_pd import InverseDynamicsPD
from edrm.control._sliding_mode import SlidingModeController
from edrm.control._time_delay import TimeDelayEstimationController
from edrm.control._inner_loop import TaskState, nominal_inverse_dynamics, task_state
from edrm.control._proposed import TaskSpaceRobustController
from edrm.control._reference_model import ReferenceModel, ReferencePropagator
from edrm.control._uncertainty_model import (
    closed_loop_matrix,
    corrective_filter_matrices,
    lqr_gains,
    place_gains,
    uncertainty_model_matrices,
)

__all__ = [
    "ActiveDisturbanceRejectionController",
    "ControlEvaluation",
    "FourierAdaptiveController",
    "InverseDynamicsPD",
    "Controller",
    "ReferenceModel",
    "ReferencePropagator",
    "ReferenceSample",
    "SlidingModeController",
    "TaskSpaceRobustController",
    "TaskState",
    "TimeDelayEstimationController",
    "closed_loop_matrix",
    "corrective_filter_matrices",
    "lqr_gains",
    "nominal_inverse_dynamics",
    "place_gains",
    "task_state",
    "uncertainty_model_matrices",
]

"""Control: the reference model, the uncertainty model and the paper's controller (eq. 11-33), and the baselines.

The names are imported on first use (PEP 562): python-control is loaded only to design gains
(``lqr_gains``, ``place_gains``), not to build or run a controller with given gains.
"""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_adrc": ["ActiveDisturbanceRejectionController"],
        "_anti_windup": ["ANTI_WINDUP_MODES", "AntiWindup", "InnerLoopState", "task_acceleration_shortfall"],
        "_base": ["ControlEvaluation", "Controller", "ReferenceSample"],
        "_fourier_adaptive": ["FourierAdaptiveController"],
        "_inner_loop": ["TaskState", "nominal_inverse_dynamics", "task_state"],
        "_inverse_dynamics_pd": ["InverseDynamicsPD"],
        "_law": [
            "ControlLaw", "LawController", "NominalView", "ReferenceView", "inverse_dynamics_voltages",
            "solve_jacobian", "torque_voltages",
        ],
        "_proposed": ["TaskSpaceRobustController"],
        "_reference_model": ["ReferenceModel", "ReferencePropagator"],
        "_search_space": ["SearchSpace", "TunedGain", "search_space"],
        "_sliding_mode": ["SlidingModeController"],
        "_time_delay": ["TimeDelayEstimationController"],
        "_uncertainty_model": [
            "closed_loop_matrix", "corrective_filter_matrices", "lqr_gains", "place_gains",
            "uncertainty_model_matrices",
        ],
    },
)  # fmt: skip

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.control._adrc import ActiveDisturbanceRejectionController
    from edrm.control._anti_windup import ANTI_WINDUP_MODES, AntiWindup, InnerLoopState, task_acceleration_shortfall
    from edrm.control._base import ControlEvaluation, Controller, ReferenceSample
    from edrm.control._fourier_adaptive import FourierAdaptiveController
    from edrm.control._inner_loop import TaskState, nominal_inverse_dynamics, task_state
    from edrm.control._inverse_dynamics_pd import InverseDynamicsPD
    from edrm.control._law import (
        ControlLaw,
        LawController,
        NominalView,
        ReferenceView,
        inverse_dynamics_voltages,
        solve_jacobian,
        torque_voltages,
    )
    from edrm.control._proposed import TaskSpaceRobustController
    from edrm.control._reference_model import ReferenceModel, ReferencePropagator
    from edrm.control._search_space import SearchSpace, TunedGain, search_space
    from edrm.control._sliding_mode import SlidingModeController
    from edrm.control._time_delay import TimeDelayEstimationController
    from edrm.control._uncertainty_model import (
        closed_loop_matrix,
        corrective_filter_matrices,
        lqr_gains,
        place_gains,
        uncertainty_model_matrices,
    )

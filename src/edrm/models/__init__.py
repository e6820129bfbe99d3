"""Models: rigid arms (the two-link arm, URDF arms), friction, loads and the electrically driven arm (eq. 1-10).

Imported on first use; Pinocchio only when a URDF arm is built.
"""

from typing import TYPE_CHECKING

from edrm._lazy import attach

__getattr__, __dir__, __all__ = attach(
    __name__,
    {
        "_arm": ["RigidArm"],
        "_electric_arm": ["ElectricallyDrivenArm", "TaskSpaceDynamics"],
        "_friction": ["JointFriction"],
        "_load": ["LoadTorque", "NoLoad", "SinusoidalLoad", "StepLoad"],
        "_nominal": ["PAPER_NOMINAL_FACTORS", "nominal_model", "scalable_parameters", "scale_parameters"],
        "_two_link": ["TwoLinkPlanarArm"],
        "_urdf": ["UrdfArm"],
    },
)

if TYPE_CHECKING:  # the same names, eagerly, for type checkers and editors
    from edrm.models._arm import RigidArm
    from edrm.models._electric_arm import ElectricallyDrivenArm, TaskSpaceDynamics
    from edrm.models._friction import JointFriction
    from edrm.models._load import LoadTorque, NoLoad, SinusoidalLoad, StepLoad
    from edrm.models._nominal import PAPER_NOMINAL_FACTORS, nominal_model, scalable_parameters, scale_parameters
    from edrm.models._two_link import TwoLinkPlanarArm
    from edrm.models._urdf import UrdfArm

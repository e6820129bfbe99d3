"""Models: rigid arms, friction, load torques and the electrically driven arm (eq. 1-10)."""

from edrm.models._arm import RigidArm
from edrm.models._electric_arm import ElectricallyDrivenArm, TaskSpaceDynamics
from edrm.models._friction import JointFriction
from edrm.models._load import LoadTorque, NoLoad, SinusoidalLoad, StepLoad
from edrm.models._nominal import PAPER_NOMINAL_FACTORS, nominal_model, scalable_parameters, scale_parameters
from edrm.models._two_link import TwoLinkPlanarArm

__all__ = [
    "PAPER_NOMINAL_FACTORS",
    "ElectricallyDrivenArm",
    "JointFriction",
    "LoadTorque",
    "NoLoad",
    "RigidArm",
    "SinusoidalLoad",
    "StepLoad",
    "TaskSpaceDynamics",
    "TwoLinkPlanarArm",
    "nominal_model",
    "scalable_parameters",
    "scale_parameters",
]

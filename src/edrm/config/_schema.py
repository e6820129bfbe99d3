"""Typed scenario schema: a TOML file is read into these models and fully validated.

Every section rejects unknown keys (with the list of allowed ones), wrong types (no silent
string-to-number conversion) and out-of-range values; :func:`edrm.config.load_scenario` turns
pydantic's errors into one :class:`~edrm.errors.ConfigError` naming key, value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import types
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import AfterValidator, Field, field_validator, model_validator

from edrm.config._arms import ARM_KINDS, TwoLinkArmConfig, UrdfArmConfig, arm_kind
from edrm.config._sections import (
    FiniteFloat,
    NonNegativeFloat,
    PerJointFinite,
    PerJointNonNegative,
    PerJointPositive,
    PositiveFloat,
    Section,
    key_doc,
)

# The tuned defaults of the baselines live with each controller (its docstring says how they were tuned).
from edrm.control._adrc import ADRC_DEFAULTS
from edrm.control._fourier_adaptive import FourierAdaptiveController
from edrm.control._sliding_mode import SMC_BOUNDARY_LAYER_DEFAULTS, SMC_DEFAULTS
from edrm.control._time_delay import TDE_DEFAULTS

_FOURIER_DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(FourierAdaptiveController)}

if TYPE_CHECKING:
    from edrm.config._build import BuiltScenario


#: Tagged sections and the tag a section gets when it leaves it out (mirrors the schema's defaults).
DEFAULT_TAGS: tuple[tuple[tuple[str, ...], str, str], ...] = (
    (("arm",), "kind", "two-link-planar"),
    (("path",), "kind", "circle"),
    (("load",), "kind", "none"),
    (("controller", "gains"), "method", "given"),
)


def with_default_tags(data: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``data`` in which tagged sections without their tag get the default tag."""
    data = dict(data)
    for path, tag, default in DEFAULT_TAGS:
        parent = data
        for key in path[:-1]:
            if not isinstance(parent.get(key), dict):
                break
            parent[key] = dict(parent[key])
            parent = parent[key]
        else:
            section = parent.get(path[-1])
            if isinstance(section, dict) and tag not in section:
                parent[path[-1]] = {tag: default, **section}
    return data


def _sections_at(keys: tuple[str, ...]) -> tuple[type[Section], ...]:
    """The section classes the scenario key ``keys`` may hold (several for a tagged one; none for anything else)."""
    models: tuple[type[Section], ...] = (Scenario,)
    for key in keys:
        fields = [field for model in models for name, field in model.model_fields.items() if key in (name, field.alias)]
        models = _section_types(fields[0].annotation) if fields else ()
    return models


def _section_types(annotation: Any) -> tuple[type[Section], ...]:
    """The :class:`Section` classes in a field's type (through ``Annotated``, unions and ``| None``)."""
    if isinstance(annotation, type) and issubclass(annotation, Section):
        return (annotation,)
    if get_origin(annotation) in (Annotated, Union, types.UnionType):
        arguments = get_args(annotation)[:1] if get_origin(annotation) is Annotated else get_args(annotation)
        return tuple(model for argument in arguments for model in _section_types(argument))
    return ()  # a number, a list, or a dict of named entries (nominal.factors, uncertainty.parameters)


_TAGS = {path: tag for path, tag, _ in DEFAULT_TAGS}


def _merged(old: Any, new: Any, keys: tuple[str, ...]) -> Any:
    """``new`` set over ``old`` at the scenario key ``keys``: a table merges into a section; anything else replaces."""
    if not (isinstance(old, dict) and isinstance(new, dict)) or not _sections_at(keys):
        return new
    tag = _TAGS.get(keys)
    if tag is not None and tag in new and new[tag] != old.get(tag):
        return new  # another kind of section: the old kind's keys do not apply
    merged = dict(old)
    for key, value in new.items():
        merged[key] = _merged(old.get(key), value, (*keys, key)) if isinstance(key, str) else value
    return merged


#: The ``[arm]`` section: one of the registered arm kinds (``edrm.config._arms.ARM_KINDS``), by its ``kind``.
ArmConfig = Annotated[TwoLinkArmConfig | UrdfArmConfig, Field(discriminator="kind")]


#: A 3 x 3 matrix as 3 rows of 3 numbers (checked to be a rotation when the scenario is built).
RotationMatrix = Annotated[
    list[Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)]], Field(min_length=3, max_length=3)
]


class TaskConfig(Section):
    """``[task]``: which coordinates of the tip are controlled (the paper's h, eq. 6).

    ``planar``: two coordinates of the tip in a world plane (``plane``); the built-in arm's task,
    in ``xy``. ``position``: the three world coordinates of the tip frame's origin.
    """

    kind: Annotated[
        Literal["planar", "position", "pose"],
        key_doc(
            "",
            "planar needs 2 actuated joints, position 3, pose 6 (URDF arms)",
            "the task coordinates h: pose adds the orientation, the rotation vector of R_ref^T R (rad)",
        ),
    ] = "planar"
    plane: Annotated[Literal["xy", "xz", "yz"], key_doc("", "planar only", "the world plane of a planar task")] = "xy"
    reference_orientation: Annotated[
        RotationMatrix | None,
        key_doc(
            "",
            "pose only; 3 rows of a rotation matrix (world frame); default: the orientation path's start, "
            "written into the scenario.toml and metrics.json of a run",
            "R_ref: the orientation coordinates are the rotation vector of R_ref^T R",
        ),
    ] = None


class OrientationConfig(Section):
    """``[orientation]``: the desired orientation of a pose task, ``R_d(t) = exp([axis] rate t) start``.

    Fixed by default (``rate = 0``); its angle away from ``task.reference_orientation`` must stay below pi minus a
    margin along the whole run (the coordinate is cut at pi).
    """

    start: Annotated[
        RotationMatrix | None,
        key_doc(
            "",
            "pose only; 3 rows of a rotation matrix (world frame); default: the tip frame's orientation at "
            "initial.q, else at initial.q_guess, else at the middle of the joints' ranges",
            "the desired orientation at t = 0",
        ),
    ] = None
    axis: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)],
        key_doc("", "a non-zero world vector (normalised)", "the axis the desired orientation turns about"),
    ] = Field(default_factory=lambda: [0.0, 0.0, 1.0])
    rate: Annotated[FiniteFloat, key_doc("rad/s", "0: a fixed orientation", "how fast it turns")] = 0.0


class PayloadConfig(Section):
    """``[payload]``: a rigid body carried by the tip frame, on the true plant only (unknown to the controller)."""

    mass: Annotated[NonNegativeFloat, key_doc("kg", "", "payload mass")] = 0.0
    com: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)],
        key_doc("m", "in the tip frame; the built-in arm takes [0, 0, 0] only", "the payload's centre of mass"),
    ] = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    inertia: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=6, max_length=6)] | None,
        key_doc(
            "kg m²",
            "[ixx, iyy, izz, ixy, ixz, iyz] about the com, tip-frame axes; leave out for a point mass (URDF arms only)",
            "the payload's rotational inertia",
        ),
    ] = None


def with_default_uncertainty(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` with the arm kind's uncertain parameters in ``nominal.factors``, ``uncertainty.parameters`` if left out.

    The field defaults are the built-in arm's (m1, m2, B, R, Jm, Km, Kb); another arm kind declares its own
    (:attr:`edrm.config._arms.ArmKind.uncertain`, e.g. ``mass`` for every link of a URDF arm).
    """
    kind = arm_kind(data)
    if kind == "two-link-planar":
        return data
    names = ARM_KINDS[kind].uncertain
    data = dict(data)
    nominal = data.get("nominal", {})
    if isinstance(nominal, dict) and "factors" not in nominal:
        data["nominal"] = {**nominal, "factors": {name: 0.7 for name in names}}
    uncertainty = data.get("uncertainty", {})
    if isinstance(uncertainty, dict) and "parameters" not in uncertainty:
        tied = uncertainty.get("tie_kb_to_km") is True
        data["uncertainty"] = {**uncertainty, "parameters": {name: {} for name in names if not (tied and name == "Kb")}}
    return data


class MotorsConfig(Section):
    """``[motors]``: PMDC motor data; a number applies to every joint, a list gives one per joint."""

    R: Annotated[PerJointPositive, key_doc("Ω", "per joint", "armature resistance")] = 1.0
    L: Annotated[
        PerJointNonNegative,
        key_doc(
            "H", "per joint; all zero (quasi-static, eq. 4) or all > 0 (currents are states)", "armature inductance"
        ),
    ] = 0.0
    Km: Annotated[PerJointPositive, key_doc("N m/A", "per joint", "torque constant")] = 0.03
    Kb: Annotated[PerJointPositive, key_doc("V s/rad", "per joint", "back-EMF constant")] = 0.03
    Jm: Annotated[PerJointNonNegative, key_doc("kg m²", "per joint", "rotor inertia")] = 1e-6
    B: Annotated[PerJointNonNegative, key_doc("N m s/rad", "per joint (motor side)", "motor viscous friction")] = 1e-4
    r: Annotated[PerJointPositive, key_doc("", "per joint", "gear ratio, q' = r θ'")] = 0.01
    current_limit: Annotated[
        PerJointPositive | None,
        key_doc(
            "A",
            "per joint; leave out for none",
            "drive current limit: L = 0 bounds u to Kb q'/r ± R i_max; L > 0 holds |i| ≤ i_max (docs: anti-windup)",
        ),
    ] = None


class FrictionConfig(Section):
    """``[friction]``: joint friction, N m s/rad (viscous) and N m (Coulomb); off by default."""

    viscous: Annotated[
        PerJointNonNegative, key_doc("N m s/rad", "per joint (joint side)", "viscous joint friction")
    ] = 0.0
    coulomb: Annotated[
        PerJointNonNegative, key_doc("N m", "per joint", "Coulomb joint friction, smoothed as tanh(q'/velocity_scale)")
    ] = 0.0
    velocity_scale: Annotated[
        PositiveFloat, key_doc("rad/s", "", "joint speed over which the Coulomb friction is smoothed")
    ] = 0.01


class NoLoadConfig(Section):
    """``[load] kind = "none"``: no external load torque (default)."""

    kind: Annotated[Literal["none"], key_doc("", "", "the external load torque")] = "none"


class StepLoadConfig(Section):
    """``[load] kind = "step"``: ``level`` N m per joint from ``start_time`` s on."""

    kind: Annotated[Literal["step"], key_doc("", "", "the external load torque")]
    level: Annotated[PerJointFinite, key_doc("N m", "per joint", "load torque from start_time on")]
    start_time: Annotated[NonNegativeFloat, key_doc("s", "", "when the step starts")] = 0.0


class SinusoidLoadConfig(Section):
    """``[load] kind = "sinusoid"``: ``amplitude sin(2 pi frequency t + phase)``, N m, Hz, rad."""

    kind: Annotated[Literal["sinusoid"], key_doc("", "", "the external load torque")]
    amplitude: Annotated[
        PerJointFinite, key_doc("N m", "per joint", "load torque amplitude of amplitude sin(2π frequency t + phase)")
    ]
    frequency: Annotated[NonNegativeFloat, key_doc("Hz", "", "load frequency")]
    phase: Annotated[FiniteFloat, key_doc("rad", "", "load phase")] = 0.0


LoadConfig = Annotated[NoLoadConfig | StepLoadConfig | SinusoidLoadConfig, Field(discriminator="kind")]

#: The parameters with "30 % uncertainty" in the paper preset (docs/design.md section 4).
PAPER_UNCERTAIN_PARAMETERS = ARM_KINDS["two-link-planar"].uncertain

#: What a parameter name may be, in the config reference (the plant checks the names when it is built).
PARAMETER_NAMES_NOTE = (
    "NAME: a motor parameter (R L Km Kb Jm B r) for every joint or one joint (R_2); for the built-in arm l1 l2 m1 "
    "m2 gravity payload_mass; for a URDF arm mass (every link) or mass_LINK, gravity, payload_mass"
)


class NominalConfig(Section):
    """``[nominal]``: the controller's model = true parameters times these factors (> 0)."""

    factors: Annotated[
        dict[str, PositiveFloat],
        key_doc(
            "",
            PARAMETER_NAMES_NOTE + "; a parameter not named is known exactly; default: 0.7 for the arm kind's "
            "uncertain parameters (m1 m2 or mass, and B R Jm Km Kb)",
            "the controller's model is the true value times this factor",
        ),
    ] = Field(default_factory=lambda: {name: 0.7 for name in PAPER_UNCERTAIN_PARAMETERS})


class GivenGainsConfig(Section):
    """``[controller.gains] method = "given"``: ``mu`` per axis, one row (all axes) or one row per axis."""

    method: Annotated[Literal["given"], key_doc("", "", "how the gains μ of the corrective term are obtained")] = (
        "given"
    )
    mu: Annotated[
        list[FiniteFloat] | list[list[FiniteFloat]],
        key_doc("", "p + 2 numbers [μ_0 … μ_(p−1), μ_w1, μ_w2] for all axes, or one such row per axis", "the gains μ"),
    ] = Field(default_factory=lambda: [236.465, 5.6916, 0.0245])


class LqrGainsConfig(Section):
    """``[controller.gains] method = "lqr"``: ``mu`` from LQR on (Lambda, Psi) with ``Q = diag(q_diagonal)``."""

    method: Annotated[Literal["lqr"], key_doc("", "", "how the gains μ of the corrective term are obtained")]
    q_diagonal: Annotated[
        list[NonNegativeFloat], key_doc("", "p + 2 numbers", "the diagonal of the LQR state weight Q")
    ]
    r_weight: Annotated[PositiveFloat, key_doc("", "", "the LQR input weight")] = 1.0


class PlaceGainsConfig(Section):
    """``[controller.gains] method = "place"``: ``mu`` placing the poles ``[[re, im], ...]`` (1/s)."""

    method: Annotated[Literal["place"], key_doc("", "", "how the gains μ of the corrective term are obtained")]
    poles: Annotated[
        list[Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)]],
        key_doc(
            "1/s", "p + 2 pairs [re, im], complex ones in conjugate pairs", "the closed-loop poles of Λ − Ψμ (eq. 33)"
        ),
    ]


GainsConfig = Annotated[GivenGainsConfig | LqrGainsConfig | PlaceGainsConfig, Field(discriminator="method")]


# the kinds are registered in edrm.control._registry; pydantic needs them spelled out in controller.kind's type
# (a test checks that the two agree)


def _controller_kind(name: str) -> str:
    """``controller.kind``: a built-in, an installed entry point or ``package.module:ClassName`` (not imported here)."""
    from edrm.control._registry import check_kind_name

    return check_kind_name(name)


class ControllerConfig(Section):
    """``[controller]``: which controller runs, and the paper's controller (eq. 11, 14, 16, 28, 32).

    ``a0``, ``a1`` also set the reference model (16) that every controller tracks; the gains of
    the other controllers are in ``[controllers.NAME]``.
    """

    kind: Annotated[
        str,
        AfterValidator(_controller_kind),
        key_doc(
            "",
            "proposed, inverse-dynamics-pd, smc, smc-boundary-layer, tde, adrc, fourier-adaptive, an installed "
            "edrm.controllers entry point, or 'package.module:ClassName' of a ControlLaw",
            "which controller runs (the comparison's names); a module named here is imported (runs its code)",
        ),
    ] = "proposed"
    parameters: Annotated[
        dict[str, Any],
        key_doc(
            "",
            "only for a ControlLaw kind",
            "the parameters of a controller written as a ControlLaw (its Parameters model checks them)",
        ),
    ] = Field(default_factory=dict)
    a0: Annotated[
        PerJointPositive,
        key_doc(
            "1/s²",
            "per task axis",
            "outer-loop and reference-model gain a0 (eq. 14, 16); every controller tracks this reference model",
        ),
    ] = 8000.0
    a1: Annotated[
        PerJointPositive, key_doc("1/s", "per task axis", "outer-loop and reference-model gain a1 (eq. 14, 16)")
    ] = 80.0
    alpha: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=1)],
        key_doc(
            "", "its length is the order p ≥ 1", "the coefficients alpha_1 … alpha_p of the uncertainty model (28)"
        ),
    ] = Field(default_factory=lambda: [0.0])
    corrective: Annotated[bool, key_doc("", "false: μ = 0, the ablation", "whether the corrective term (32) is on")] = (
        True
    )
    anti_windup: Annotated[
        Literal["back-calculation", "conditional", "none"],
        key_doc(
            "",
            "",
            "what the controller's integrating and estimating states do while u is at simulation.voltage_limit "
            "(docs: anti-windup)",
        ),
    ] = "back-calculation"
    anti_windup_time: Annotated[
        PositiveFloat, key_doc("s", "", "tracking time T_t of back-calculation: saturated filter poles at -1/T_t")
    ] = 0.01
    gains: GainsConfig = Field(default_factory=GivenGainsConfig)

    @model_validator(mode="after")
    def _parameters_only_for_laws(self) -> ControllerConfig:
        from edrm.control._registry import takes_parameters

        if self.parameters and not takes_parameters(self.kind):
            raise ValueError(
                f"controller.parameters: {sorted(self.parameters)!r} is not allowed with the built-in kind "
                f"{self.kind!r}: a built-in controller's gains are in [controllers.{self.kind}] (or [controller])"
            )
        return self


class InverseDynamicsPDConfig(Section):
    """``[controllers.inverse-dynamics-pd]``: the paper's loops without the uncertainty model.

    ``integral_gain`` ki (1/s).
    """

    integral_gain: Annotated[NonNegativeFloat, key_doc("1/s", "", "integral gain ki (PID when > 0)")] = 0.0


class SlidingModeConfig(Section):
    """``[controllers.smc]``: switching sliding-mode control with an explicit uncertainty bound.

    ``surface_slope`` lambda (1/s), ``bound`` K on |eta| (m/s^2), ``linear_gain`` (1/s).
    """

    surface_slope: Annotated[PerJointPositive, key_doc("1/s", "per task axis", "slope λ of the sliding surface")] = (
        SMC_DEFAULTS["surface_slope"]
    )
    bound: Annotated[PerJointNonNegative, key_doc("m/s²", "per task axis", "the bound K on |η|")] = SMC_DEFAULTS[
        "bound"
    ]
    linear_gain: Annotated[NonNegativeFloat, key_doc("1/s", "", "linear gain added to the switching term")] = (
        SMC_DEFAULTS["linear_gain"]
    )


class SlidingModeBoundaryLayerConfig(SlidingModeConfig):
    """``[controllers.smc-boundary-layer]``: as ``smc`` with sat(s / boundary_layer) (m/s) for sgn(s)."""

    boundary_layer: Annotated[PositiveFloat, key_doc("m/s", "", "width φ of sat(s/φ), which replaces sgn(s)")] = (
        SMC_BOUNDARY_LAYER_DEFAULTS["boundary_layer"]
    )


class TimeDelayConfig(Section):
    """``[controllers.tde]``: time-delay estimation; PD gains ``kp`` (1/s^2) and ``kd`` (1/s)."""

    kp: Annotated[PositiveFloat, key_doc("1/s²", "", "proportional gain")] = TDE_DEFAULTS["kp"]
    kd: Annotated[PositiveFloat, key_doc("1/s", "", "derivative gain")] = TDE_DEFAULTS["kd"]


class AdrcConfig(Section):
    """``[controllers.adrc]``: linear ADRC; ``observer_bandwidth`` and ``controller_bandwidth`` (rad/s)."""

    observer_bandwidth: Annotated[PositiveFloat, key_doc("rad/s", "", "bandwidth of the extended-state observer")] = (
        ADRC_DEFAULTS["observer_bandwidth"]
    )
    controller_bandwidth: Annotated[PositiveFloat, key_doc("rad/s", "", "bandwidth of the state feedback")] = (
        ADRC_DEFAULTS["controller_bandwidth"]
    )


class FourierAdaptiveConfig(Section):
    """``[controllers.fourier-adaptive]``: Fourier-series uncertainty estimate with an adaptation law.

    ``surface_slope`` lambda and ``gain`` k (1/s), ``adaptation_rate`` gamma, ``leakage`` sigma
    (1/s), ``harmonics`` N and ``base_frequency`` w0 (rad/s); defaults: the controller's own.
    """

    surface_slope: Annotated[PositiveFloat, key_doc("1/s", "", "slope λ of the sliding surface")] = _FOURIER_DEFAULTS[
        "surface_slope"
    ]
    gain: Annotated[PositiveFloat, key_doc("1/s", "", "feedback gain k")] = _FOURIER_DEFAULTS["gain"]
    adaptation_rate: Annotated[NonNegativeFloat, key_doc("", "", "adaptation rate gamma")] = _FOURIER_DEFAULTS[
        "adaptation_rate"
    ]
    leakage: Annotated[NonNegativeFloat, key_doc("1/s", "", "leakage sigma of the adaptation law")] = _FOURIER_DEFAULTS[
        "leakage"
    ]
    harmonics: Annotated[
        Annotated[int, Field(ge=1, le=50)], key_doc("", "", "number N of harmonics of the Fourier series")
    ] = _FOURIER_DEFAULTS["harmonics"]
    base_frequency: Annotated[PositiveFloat, key_doc("rad/s", "", "base frequency w0 of the Fourier series")] = (
        _FOURIER_DEFAULTS["base_frequency"]
    )


class ControllersConfig(Section):
    """``[controllers.NAME]``: the gains of each baseline controller (documented, tuned defaults)."""

    inverse_dynamics_pd: InverseDynamicsPDConfig = Field(
        default_factory=InverseDynamicsPDConfig, alias="inverse-dynamics-pd"
    )
    smc: SlidingModeConfig = Field(default_factory=SlidingModeConfig)
    smc_boundary_layer: SlidingModeBoundaryLayerConfig = Field(
        default_factory=SlidingModeBoundaryLayerConfig, alias="smc-boundary-layer"
    )
    tde: TimeDelayConfig = Field(default_factory=TimeDelayConfig)
    adrc: AdrcConfig = Field(default_factory=AdrcConfig)
    fourier_adaptive: FourierAdaptiveConfig = Field(default_factory=FourierAdaptiveConfig, alias="fourier-adaptive")


class CirclePathConfig(Section):
    """``[path] kind = "circle"``: centre (m), radius (m), angular rate (rad/s), phase (rad); eq. (40)."""

    kind: Annotated[Literal["circle"], key_doc("", "", "the desired path V_d")] = "circle"
    center: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=2, max_length=3)],
        key_doc(
            "m", "2 coordinates for a planar task, 3 (x, y, z) for a position task", "centre of the circle (eq. 40)"
        ),
    ] = Field(default_factory=lambda: [0.35, 0.35])
    normal: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)] | None,
        key_doc(
            "",
            "3D circles only; default [0, 0, 1]; the start (phase 0) lies along world x projected onto the plane",
            "normal of the circle's plane (the circle runs counter-clockwise about it)",
        ),
    ] = None
    radius: Annotated[PositiveFloat, key_doc("m", "", "radius of the circle")] = 0.15
    angular_rate: Annotated[FiniteFloat, key_doc("rad/s", "", "angular rate along the circle")] = math.pi
    phase: Annotated[FiniteFloat, key_doc("rad", "", "angle of the start on the circle")] = 0.0

    @model_validator(mode="after")
    def _normal_in_3d(self) -> CirclePathConfig:
        if self.normal is not None and len(self.center) != 3:
            raise ValueError(f"normal is for a circle in space (3 centre coordinates); center = {list(self.center)!r}")
        return self


class PointPathConfig(Section):
    """``[path] kind = "point"``: a fixed set point (m)."""

    kind: Annotated[Literal["point"], key_doc("", "", "the desired path V_d")]
    target: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=2, max_length=3)],
        key_doc("m", "one coordinate per task axis", "the set point"),
    ]


PathConfig = Annotated[CirclePathConfig | PointPathConfig, Field(discriminator="kind")]


class InitialConfig(Section):
    """``[initial]``: the start state.

    By default the arm is at rest at the path's start, ``q`` from inverse kinematics: the built-in arm's
    closed form on the chosen ``elbow`` branch, or for any arm the solution found from ``q_guess``
    (default: the middle of each joint's range); ``q`` (rad) overrides that. ``qd`` in rad/s,
    ``current`` in A (used only when the motors have inductance); one value per actuated joint.
    """

    elbow: Annotated[
        Literal["q2-positive", "q2-negative"] | None,
        key_doc(
            "",
            "built-in arm only (a URDF arm takes q_guess); leave out for q2-positive",
            "the inverse-kinematics branch for the start",
        ),
    ] = None
    q_guess: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=1)] | None,
        key_doc(
            "rad",
            "one per actuated joint; default: the middle of each joint's range (the built-in arm: elbow)",
            "where inverse kinematics starts; it picks the solution",
        ),
    ] = None
    q: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=1)] | None,
        key_doc("rad", "one per actuated joint", "start angles; overrides the inverse-kinematics start"),
    ] = None
    qd: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=1)] | None,
        key_doc("rad/s", "one per actuated joint; default 0", "start joint speeds"),
    ] = None
    current: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=1)] | None,
        key_doc("A", "one per joint; used only when L > 0; default 0", "start armature currents"),
    ] = None


def _known_plant_engine(name: str) -> str:
    """``simulation.plant_engine``: a name of the registry (:data:`edrm.plants.PLANT_ENGINES`)."""
    from edrm.plants import PLANT_ENGINES

    if name not in PLANT_ENGINES:
        raise ValueError(f"use one of {', '.join(map(repr, PLANT_ENGINES))}")
    return name


class SimulationConfig(Section):
    """``[simulation]``: horizon (s), control rate (Hz), RK4 sub-steps, mode and limits."""

    duration: Annotated[PositiveFloat, key_doc("s", "", "horizon")] = 10.0
    control_rate: Annotated[PositiveFloat, key_doc("Hz", "", "rate of the controller")] = 1000.0
    substeps: Annotated[
        Annotated[int, Field(ge=1, le=100_000)],
        key_doc("", "", "minimum RK4 steps per control period (more are taken when L > 0, so that a step is ≤ L/(2R))"),
    ] = 1
    control_mode: Annotated[
        Literal["sampled", "continuous"],
        key_doc("", "", '"sampled": zero-order hold; "continuous": the controller is evaluated at every RK4 stage'),
    ] = "sampled"
    voltage_limit: Annotated[PositiveFloat | None, key_doc("V", "leave out for none", "symmetric saturation of u")] = (
        None
    )
    max_joint_speed: Annotated[PositiveFloat, key_doc("rad/s", "", "a faster joint is reported as divergence")] = 100.0
    singularity_threshold: Annotated[
        Annotated[float, Field(gt=0, lt=1)],
        key_doc("", "", "sigma_min(J) / sigma_max(J) below it stops the run (Assumption 1)"),
    ] = 1e-3
    computation_delay: Annotated[
        bool, key_doc("", "", "true: voltages are applied one sample after they are computed")
    ] = False
    plant_engine: Annotated[
        Annotated[str, AfterValidator(_known_plant_engine)],
        key_doc(
            "", "", '"edrm": edrm\'s model of the arm and motors; "mujoco": the same plant built and stepped by MuJoCo'
        ),
    ] = "edrm"


class SensorsConfig(Section):
    """``[sensors]``: what the controller measures; off by default (exact q and q').

    ``encoder_counts`` per joint revolution (quantised angles), ``position_noise`` (rad) and
    ``velocity_noise`` (rad/s) standard deviations of white noise, ``noise_seed``. A single run
    draws its noise from ``noise_seed``; each Monte Carlo trial draws its own from its trial seed
    (:func:`edrm.studies.trial_noise_seed`), so studies do not use ``noise_seed``.
    """

    encoder_counts: Annotated[
        Annotated[int, Field(ge=1)] | None,
        key_doc("counts/rev", "leave out for exact angles", "the controller sees q rounded to 2π/counts"),
    ] = None
    position_noise: Annotated[
        NonNegativeFloat,
        key_doc("rad", "", "standard deviation of white noise on the measured q (one draw per sample)"),
    ] = 0.0
    velocity_noise: Annotated[
        NonNegativeFloat, key_doc("rad/s", "", "standard deviation of white noise on the measured q'")
    ] = 0.0
    noise_seed: Annotated[
        Annotated[int, Field(ge=0)],
        key_doc("", "", "seed of a single run's noise (each Monte Carlo trial uses its own)"),
    ] = 0


class DistributionConfig(Section):
    """One uncertain parameter of ``[uncertainty.parameters]``, as a factor on its scenario value.

    ``uniform``: the factor is uniform on ``[1 - spread, 1 + spread]`` (spread < 1, so that the
    parameter stays positive). ``normal``: the factor is normal with mean 1 and standard deviation
    ``spread``, truncated to ``[lower, upper]`` (defaults ``1 -/+ 3 spread``; lower must be > 0).
    """

    distribution: Annotated[
        Literal["uniform", "normal"],
        key_doc(
            "",
            "",
            '"uniform": factor uniform on [1 − spread, 1 + spread]; '
            '"normal": factor normal (mean 1, std spread) truncated to [lower, upper]',
        ),
    ] = "uniform"
    spread: Annotated[
        NonNegativeFloat,
        key_doc(
            "",
            "< 1 for uniform (the parameter must stay positive)",
            "spread of the factor on the parameter's scenario value",
        ),
    ] = 0.3
    lower: Annotated[
        PositiveFloat | None,
        key_doc("", "normal only; 0 < lower < upper; default 1 − 3·spread", "lower bound of the factor"),
    ] = None
    upper: Annotated[
        PositiveFloat | None, key_doc("", "normal only; default 1 + 3·spread", "upper bound of the factor")
    ] = None

    @model_validator(mode="after")
    def _keeps_parameter_positive(self) -> DistributionConfig:
        if self.distribution == "uniform":
            if self.lower is not None or self.upper is not None:
                raise ValueError("lower and upper apply to the normal distribution; a uniform one is set by its spread")
            if self.spread >= 1.0:
                raise ValueError(
                    f"spread {self.spread!r} is not allowed for a uniform factor: "
                    "it must be < 1 so that the parameter stays positive"
                )
        else:
            lower = 1.0 - 3.0 * self.spread if self.lower is None else self.lower
            upper = 1.0 + 3.0 * self.spread if self.upper is None else self.upper
            if lower <= 0.0:
                raise ValueError(
                    f"spread {self.spread!r} reaches non-positive factors within 3 standard deviations: give lower > 0"
                )
            if not lower < upper:
                raise ValueError(f"lower ({lower!r}) must be below upper ({upper!r})")
        return self

    def bounds(self) -> tuple[float, float]:
        """The factor's support ``(lower, upper)``."""
        if self.distribution == "uniform":
            return 1.0 - self.spread, 1.0 + self.spread
        return (
            1.0 - 3.0 * self.spread if self.lower is None else self.lower,
            1.0 + 3.0 * self.spread if self.upper is None else self.upper,
        )


class UncertaintyConfig(Section):
    """``[uncertainty]``: how Monte Carlo trials sample the true plant (the controller keeps its model).

    ``parameters`` maps a parameter name to its distribution; a group name is sampled independently
    for each member (a motor parameter such as ``R`` for each joint, a URDF arm's ``mass`` for each
    link). Default (the paper's "30 %"): each of the arm kind's uncertain parameters (built-in arm:
    m1, m2, B, R, Jm, Km, Kb; URDF arm: mass, B, R, Jm, Km, Kb) uniform within +/-30 % of its value.

    ``tie_kb_to_km`` (default false): in SI units a real motor's back-EMF constant Kb (V s/rad)
    and torque constant Km (N m/A) are the same constant, so a sampled motor should keep their
    ratio. When true, Kb is not sampled on its own: each joint's Kb gets the factor drawn for that
    joint's Km (factor 1 when Km is not declared either), so ``Kb_j / Km_j`` stays the scenario's
    ratio in every trial. Kb must then not be declared in ``parameters``; leaving ``parameters``
    out gives the default list without Kb.
    """

    parameters: dict[str, DistributionConfig] = Field(
        default_factory=lambda: {name: DistributionConfig() for name in PAPER_UNCERTAIN_PARAMETERS}
    )
    tie_kb_to_km: Annotated[
        bool,
        key_doc(
            "",
            "Kb must then not be in [uncertainty.parameters] (the default list drops it)",
            "true: each joint's Kb gets the factor drawn for its Km",
        ),
    ] = False

    @model_validator(mode="before")
    @classmethod
    def _default_list_without_kb(cls, data: Any) -> Any:
        # the default list samples Kb; with Kb tied to Km it is the same list less Kb
        if isinstance(data, dict) and data.get("tie_kb_to_km") is True and "parameters" not in data:
            data = {**data, "parameters": {name: {} for name in PAPER_UNCERTAIN_PARAMETERS if name != "Kb"}}
        return data

    @field_validator("tie_kb_to_km")
    @classmethod
    def _kb_not_sampled_when_tied(cls, tie: bool, info: Any) -> bool:
        # validated after ``parameters`` (field order), so the declared table is in info.data
        if tie and "Kb" in (info.data.get("parameters") or {}):
            raise ValueError(
                "Kb is also declared in [uncertainty.parameters]; a tied Kb takes the factor drawn for Km, so "
                "remove Kb from [uncertainty.parameters] or set tie_kb_to_km = false"
            )
        return tie


class Scenario(Section):
    """A whole closed-loop experiment, as read from TOML; every default is the ``paper`` preset's.

    A scenario is immutable (its lists and tables are frozen too). Change it with
    :meth:`with_` (validated like a file), turn it into
    model objects with :meth:`build`, and write it back with :meth:`to_toml`.

    Examples
    --------
    >>> import edrm
    >>> scenario = edrm.scenarios.paper().with_({"controller.corrective": False, "simulation.duration": 2.0})
    >>> scenario.controller.corrective
    False
    """

    name: Annotated[
        str, key_doc("", "", "the scenario's name; a file read without one is named after the file (without .toml)")
    ] = "paper"
    description: Annotated[str, key_doc("", "", "free text shown by `edrm scenario list`")] = ""
    arm: ArmConfig = Field(default_factory=TwoLinkArmConfig)
    task: TaskConfig = Field(default_factory=TaskConfig)
    payload: PayloadConfig = Field(default_factory=PayloadConfig)
    orientation: OrientationConfig = Field(default_factory=OrientationConfig)
    motors: MotorsConfig = Field(default_factory=MotorsConfig)
    friction: FrictionConfig = Field(default_factory=FrictionConfig)
    load: LoadConfig = Field(default_factory=NoLoadConfig)
    nominal: NominalConfig = Field(default_factory=NominalConfig)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    path: PathConfig = Field(default_factory=CirclePathConfig)
    initial: InitialConfig = Field(default_factory=InitialConfig)
    simulation: SimulationConfig = Field(default_factory=SimulationConfig)
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    uncertainty: UncertaintyConfig = Field(default_factory=UncertaintyConfig)
    controllers: ControllersConfig = Field(default_factory=ControllersConfig)

    @model_validator(mode="before")
    @classmethod
    def _default_kinds(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        return with_default_uncertainty(with_default_tags(data))

    def with_(self, changes: dict[str, Any] | None = None, /, **sections: Any) -> Scenario:
        """A validated copy with some values changed.

        A table (a dict) given for a section merges into it key by key, at any depth, as dotted keys do:
        ``with_(controller={"a0": 9000.0})`` is ``with_({"controller.a0": 9000.0})`` and keeps every other
        controller key, ``a1`` included. What replaces: any other value, a list in particular (a per-joint list
        is given whole); a table of named entries (``nominal.factors``, ``uncertainty.parameters``: the table is
        the set of entries, so ``{"nominal.factors": {}}`` samples none); and a tagged section given with
        another tag (``{"path": {"kind": "point", "target": [0.5, 0.3]}}``; the other kind's keys do not apply),
        whose keys left out take their defaults.

        Parameters
        ----------
        changes : dict, optional
            Dotted keys to new values, e.g. ``{"controller.a0": 4000.0, "motors.L": 1e-3}``; a section's key
            may be given a table (``{"controller.gains": {"mu": [200.0, 5.0, 0.02]}}``).
        **sections
            Top-level keys as keyword arguments, applied after ``changes`` (``duration`` is
            ``simulation.duration`` only via ``changes``); e.g. ``with_(name="mine", simulation={"duration": 2.0})``.

        Raises
        ------
        ConfigError
            If the changed scenario is invalid (same messages as for a file).

        Examples
        --------
        >>> import edrm
        >>> tuned = edrm.scenarios.paper().with_({"controller.a1": 90.0})
        >>> merged = tuned.with_(controller={"a0": 9000.0})
        >>> merged.controller.a0, merged.controller.a1
        (9000.0, 90.0)
        """
        from edrm.config._errors import validate_scenario_data
        from edrm.errors import ConfigError

        if changes is not None and not isinstance(changes, dict):
            raise ConfigError(f"with_(): changes must be a dict of dotted keys to values, got {type(changes).__name__}")
        return validate_scenario_data(self.changed_data({**(changes or {}), **sections}), source="with_()")

    def changed_data(self, changes: dict[str, Any]) -> dict[str, Any]:
        """The scenario's data (``model_dump``, JSON types) with the dotted keys of ``changes`` set, not validated.

        A missing or non-table parent of a key becomes a table; a table merges into a section as
        :meth:`with_` says. :meth:`with_` validates the result.
        """
        from edrm.errors import ConfigError

        data = self.model_dump(mode="json", by_alias=True)
        for dotted, value in changes.items():
            if not isinstance(dotted, str):
                raise ConfigError(
                    f"with_(): {dotted!r} is not a key; keys are dotted strings such as 'simulation.duration'"
                )
            keys = tuple(dotted.split("."))
            target = data
            for key in keys[:-1]:
                if not isinstance(target.get(key), dict):
                    target[key] = {}
                target = target[key]
            target[keys[-1]] = _merged(target.get(keys[-1]), value, keys)
        return data

    def to_toml(self) -> str:
        """The scenario as TOML text that :func:`edrm.load_scenario` reads back to an equal scenario."""
        from edrm.config._toml import scenario_to_toml

        return scenario_to_toml(self)

    def build(self) -> BuiltScenario:
        """The model objects: plant, nominal model, controller, path, reference model, options."""
        from edrm.config._build import build_scenario

        return build_scenario(self)

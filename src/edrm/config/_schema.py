"""Typed scenario schema: a TOML file is read into these models and fully validated.

Every section rejects unknown keys (with the list of allowed ones), wrong types (no silent
string-to-number conversion) and out-of-range values; :func:`edrm.config.load_scenario` turns
pydantic's errors into one :class:`~edrm.errors.ConfigError` naming key, value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

# The tuned defaults of the baselines live with each controller (its docstring says how they were tuned).
from edrm.control._adrc import ADRC_DEFAULTS
from edrm.control._fourier_adaptive import FourierAdaptiveController
from edrm.control._sliding_mode import SMC_BOUNDARY_LAYER_DEFAULTS, SMC_DEFAULTS
from edrm.control._time_delay import TDE_DEFAULTS

_FOURIER_DEFAULTS: dict[str, Any] = {f.name: f.default for f in dataclasses.fields(FourierAdaptiveController)}

if TYPE_CHECKING:
    from edrm.config._build import BuiltScenario


def key_doc(unit: str, note: str, meaning: str) -> Any:
    """The documentation of one config key, for the generated config reference (``edrm.config._reference``).

    Parameters
    ----------
    unit : str
        The SI unit, ``""`` for a dimensionless value or a name.
    note : str
        What the schema's constraints do not say about the allowed values (``""`` for nothing).
    meaning : str
        What the key does.

    Returns
    -------
    pydantic.fields.FieldInfo
        Metadata for ``Annotated[type, key_doc(...)]``: it changes no validation, only the JSON schema.
    """
    return Field(description=meaning, json_schema_extra={"unit": unit, "note": note})


PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PerJointPositive = PositiveFloat | Annotated[list[PositiveFloat], Field(min_length=1)]
PerJointNonNegative = NonNegativeFloat | Annotated[list[NonNegativeFloat], Field(min_length=1)]
PerJointFinite = FiniteFloat | Annotated[list[FiniteFloat], Field(min_length=1)]


class FrozenDict(dict):
    """A dict that refuses changes: the tables inside a frozen scenario."""

    def _refuse(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("a scenario is immutable: use Scenario.with_() to change it")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _refuse  # type: ignore[assignment]

    def __reduce__(self) -> tuple:
        # pickle and deepcopy would rebuild a dict subclass item by item through __setitem__; the
        # constructor fills it without that (and the items, frozen themselves, reduce the same way)
        return (FrozenDict, (dict(self),))


class FrozenList(list):
    """A list that refuses changes: the arrays inside a frozen scenario."""

    def _refuse(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("a scenario is immutable: use Scenario.with_() to change it")

    __setitem__ = __delitem__ = __iadd__ = __imul__ = _refuse  # type: ignore[assignment]
    append = extend = insert = pop = remove = clear = sort = reverse = _refuse

    def __reduce__(self) -> tuple:
        # as FrozenDict.__reduce__: the constructor, not extend(), which unpickling would call
        return (FrozenList, (list(self),))


def _freeze(value: Any) -> Any:
    if isinstance(value, list) and not isinstance(value, FrozenList):
        return FrozenList(_freeze(item) for item in value)
    if isinstance(value, dict) and not isinstance(value, FrozenDict):
        return FrozenDict({key: _freeze(item) for key, item in value.items()})
    return value


class Section(BaseModel):
    """Base of every config section: frozen, strict types, unknown keys rejected by name.

    After validation its lists become :class:`FrozenList` and its tables :class:`FrozenDict`, so that nothing
    inside a scenario can change without passing validation again.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, populate_by_name=False)

    def model_post_init(self, context: Any, /) -> None:
        for name in type(self).model_fields:
            value = getattr(self, name)
            if isinstance(value, (list, dict)):
                object.__setattr__(self, name, _freeze(value))

    @model_validator(mode="before")
    @classmethod
    def _reject_unknown_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            keys = [field.alias or name for name, field in cls.model_fields.items()]
            unknown = [key for key in data if key not in keys]
            if unknown:
                allowed = ", ".join(keys)
                names = ", ".join(repr(key) for key in unknown)
                raise ValueError(f"unknown key {names}; allowed keys: {allowed}")
        return data


#: Tagged sections and the tag a section gets when it leaves it out (mirrors the schema's defaults).
DEFAULT_TAGS: tuple[tuple[tuple[str, ...], str, str], ...] = (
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


class TwoLinkArmConfig(Section):
    """``[arm]``: the paper's planar two-link arm (eq. 38); lengths in m, masses in kg."""

    kind: Annotated[Literal["two-link-planar"], key_doc("", "", "the arm")] = "two-link-planar"
    l1: Annotated[PositiveFloat, key_doc("m", "", "length of link 1")] = 0.4318
    l2: Annotated[PositiveFloat, key_doc("m", "", "length of link 2")] = 0.6491
    m1: Annotated[PositiveFloat, key_doc("kg", "", "mass of link 1 (a point mass at the link's end)")] = 3.0
    m2: Annotated[PositiveFloat, key_doc("kg", "", "mass of link 2 (a point mass at the link's end)")] = 1.0
    gravity: Annotated[NonNegativeFloat, key_doc("m/s²", "", "gravitational acceleration, along −y")] = 9.81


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

NOMINAL_PARAMETER_NAMES = ("l1", "l2", "m1", "m2", "gravity", "R", "L", "Km", "Kb", "Jm", "B", "r")
#: The parameters with "30 % uncertainty" in the paper preset (docs/design.md section 4).
PAPER_UNCERTAIN_PARAMETERS = ("m1", "m2", "B", "R", "Jm", "Km", "Kb")


def _require_parameter_names(table: dict[str, Any]) -> dict[str, Any]:
    """``table`` itself, if every key names a plant parameter."""
    unknown = [name for name in table if name not in NOMINAL_PARAMETER_NAMES]
    if unknown:
        names = ", ".join(repr(name) for name in unknown)
        raise ValueError(f"unknown key {names}; allowed parameters: {', '.join(NOMINAL_PARAMETER_NAMES)}")
    return table


class NominalConfig(Section):
    """``[nominal]``: the controller's model = true parameters times these factors (> 0)."""

    factors: Annotated[
        dict[str, PositiveFloat],
        key_doc(
            "",
            "NAME from l1 l2 m1 m2 gravity R L Km Kb Jm B r; a parameter not named is known exactly",
            "the controller's model is the true value times this factor",
        ),
    ] = Field(default_factory=lambda: {name: 0.7 for name in PAPER_UNCERTAIN_PARAMETERS})

    _known_parameters = field_validator("factors")(lambda cls, factors: _require_parameter_names(factors))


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


CONTROLLER_NAMES = ("proposed", "inverse-dynamics-pd", "smc", "smc-boundary-layer", "tde", "adrc", "fourier-adaptive")


class ControllerConfig(Section):
    """``[controller]``: which controller runs, and the paper's controller (eq. 11, 14, 16, 28, 32).

    ``a0``, ``a1`` also set the reference model (16) that every controller tracks; the gains of
    the other controllers are in ``[controllers.NAME]``.
    """

    kind: Annotated[
        Literal["proposed", "inverse-dynamics-pd", "smc", "smc-boundary-layer", "tde", "adrc", "fourier-adaptive"],
        key_doc("", "", "which controller runs (the comparison's names)"),
    ] = "proposed"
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
    gains: GainsConfig = Field(default_factory=GivenGainsConfig)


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
        Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)],
        key_doc("m", "", "centre of the circle (eq. 40)"),
    ] = Field(default_factory=lambda: [0.35, 0.35])
    radius: Annotated[PositiveFloat, key_doc("m", "", "radius of the circle")] = 0.15
    angular_rate: Annotated[FiniteFloat, key_doc("rad/s", "", "angular rate along the circle")] = math.pi
    phase: Annotated[FiniteFloat, key_doc("rad", "", "angle of the start on the circle")] = 0.0


class PointPathConfig(Section):
    """``[path] kind = "point"``: a fixed set point (m)."""

    kind: Annotated[Literal["point"], key_doc("", "", "the desired path V_d")]
    target: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)], key_doc("m", "", "the set point")
    ]


PathConfig = Annotated[CirclePathConfig | PointPathConfig, Field(discriminator="kind")]


class InitialConfig(Section):
    """``[initial]``: the start state.

    By default the arm is at rest at the path's start, ``q`` from inverse kinematics with the
    chosen ``elbow`` branch; ``q`` (rad) overrides that. ``qd`` in rad/s, ``current`` in A (used
    only when the motors have inductance).
    """

    elbow: Annotated[
        Literal["q2-positive", "q2-negative"], key_doc("", "", "the inverse-kinematics branch for the start")
    ] = "q2-positive"
    q: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)] | None,
        key_doc("rad", "", "start angles; overrides the inverse-kinematics start"),
    ] = None
    qd: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)], key_doc("rad/s", "", "start joint speeds")
    ] = Field(default_factory=lambda: [0.0, 0.0])
    current: Annotated[
        Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)],
        key_doc("A", "used only when L > 0", "start armature currents"),
    ] = Field(default_factory=lambda: [0.0, 0.0])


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

    ``parameters`` maps a parameter name to its distribution; motor parameters are sampled
    independently for each joint. Default (the paper's "30 %"): m1, m2, B, R, Jm, Km, Kb each
    uniform within +/-30 % of its value.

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

    _known_parameters = field_validator("parameters")(lambda cls, parameters: _require_parameter_names(parameters))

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
    arm: TwoLinkArmConfig = Field(default_factory=TwoLinkArmConfig)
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
        return with_default_tags(data) if isinstance(data, dict) else data

    def with_(self, changes: dict[str, Any] | None = None, /, **sections: Any) -> Scenario:
        """A validated copy with some values changed.

        Parameters
        ----------
        changes : dict, optional
            Dotted keys to new values, e.g. ``{"controller.a0": 4000.0, "motors.L": 1e-3}``;
            a whole section may be given as a dict (``{"path": {"kind": "point", "target": [0.5, 0.3]}}``).
        **sections
            Top-level keys as keyword arguments (``duration`` is ``simulation.duration`` only via
            ``changes``); e.g. ``with_(name="mine")``.

        Raises
        ------
        ConfigError
            If the changed scenario is invalid (same messages as for a file).
        """
        from edrm.config._errors import validate_scenario_data
        from edrm.errors import ConfigError

        if changes is not None and not isinstance(changes, dict):
            raise ConfigError(f"with_(): changes must be a dict of dotted keys to values, got {type(changes).__name__}")
        data = self.model_dump(mode="json", by_alias=True)
        for dotted, value in {**(changes or {}), **sections}.items():
            if not isinstance(dotted, str):
                raise ConfigError(
                    f"with_(): {dotted!r} is not a key; keys are dotted strings such as 'simulation.duration'"
                )
            keys = dotted.split(".")
            target = data
            for key in keys[:-1]:
                if not isinstance(target.get(key), dict):
                    target[key] = {}
                target = target[key]
            target[keys[-1]] = value
        return validate_scenario_data(data, source="with_()")

    def to_toml(self) -> str:
        """The scenario as TOML text that :func:`edrm.load_scenario` reads back to an equal scenario."""
        from edrm.config._toml import scenario_to_toml

        return scenario_to_toml(self)

    def build(self) -> BuiltScenario:
        """The model objects: plant, nominal model, controller, path, reference model, options."""
        from edrm.config._build import build_scenario

        return build_scenario(self)

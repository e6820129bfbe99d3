"""Typed scenario schema: a TOML file is read into these models and fully validated.

Every section rejects unknown keys (with the list of allowed ones), wrong types (no silent
string-to-number conversion) and out-of-range values; :func:`edrm.config.load_scenario` turns
pydantic's errors into one :class:`~edrm.errors.ConfigError` naming key, value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

# The tuned defaults of the baselines live with each controller (its docstring says how they were tuned).
from edrm.control._adrc import ADRC_DEFAULTS
from edrm.control._fourier_adaptive import FourierAdaptiveController
from edrm.control._sliding_mode import SMC_BOUNDARY_LAYER_DEFAULTS, SMC_DEFAULTS
from edrm.control._time_delay import TDE_DEFAULTS

_FOURIER_FIELDS = {f.name: f for f in dataclasses.fields(FourierAdaptiveController)}

if TYPE_CHECKING:
    from edrm.config._build import BuiltScenario

PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PerJointPositive = Union[PositiveFloat, Annotated[list[PositiveFloat], Field(min_length=1)]]
PerJointNonNegative = Union[NonNegativeFloat, Annotated[list[NonNegativeFloat], Field(min_length=1)]]
PerJointFinite = Union[FiniteFloat, Annotated[list[FiniteFloat], Field(min_length=1)]]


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
    append = extend = insert = pop = remove = clear = sort = reverse = _refuse  # type: ignore[assignment]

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

    kind: Literal["two-link-planar"] = "two-link-planar"
    l1: PositiveFloat = 0.4318
    l2: PositiveFloat = 0.6491
    m1: PositiveFloat = 3.0
    m2: PositiveFloat = 1.0
    gravity: NonNegativeFloat = 9.81


class MotorsConfig(Section):
    """``[motors]``: PMDC motor data; a number applies to every joint, a list gives one per joint."""

    R: PerJointPositive = 1.0
    L: PerJointNonNegative = 0.0
    Km: PerJointPositive = 0.03
    Kb: PerJointPositive = 0.03
    Jm: PerJointNonNegative = 1e-6
    B: PerJointNonNegative = 1e-4
    r: PerJointPositive = 0.01


class FrictionConfig(Section):
    """``[friction]``: joint friction, N m s/rad (viscous) and N m (Coulomb); off by default."""

    viscous: PerJointNonNegative = 0.0
    coulomb: PerJointNonNegative = 0.0
    velocity_scale: PositiveFloat = 0.01


class NoLoadConfig(Section):
    """``[load] kind = "none"``: no external load torque (default)."""

    kind: Literal["none"] = "none"


class StepLoadConfig(Section):
    """``[load] kind = "step"``: ``level`` N m per joint from ``start_time`` s on."""

    kind: Literal["step"]
    level: PerJointFinite
    start_time: NonNegativeFloat = 0.0


class SinusoidLoadConfig(Section):
    """``[load] kind = "sinusoid"``: ``amplitude sin(2 pi frequency t + phase)``, N m, Hz, rad."""

    kind: Literal["sinusoid"]
    amplitude: PerJointFinite
    frequency: NonNegativeFloat
    phase: FiniteFloat = 0.0


LoadConfig = Annotated[Union[NoLoadConfig, StepLoadConfig, SinusoidLoadConfig], Field(discriminator="kind")]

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

    factors: dict[str, PositiveFloat] = Field(
        default_factory=lambda: {name: 0.7 for name in PAPER_UNCERTAIN_PARAMETERS}
    )

    _known_parameters = field_validator("factors")(lambda cls, factors: _require_parameter_names(factors))


class GivenGainsConfig(Section):
    """``[controller.gains] method = "given"``: ``mu`` per axis, one row (all axes) or one row per axis."""

    method: Literal["given"] = "given"
    mu: Union[list[FiniteFloat], list[list[FiniteFloat]]] = Field(default_factory=lambda: [236.465, 5.6916, 0.0245])


class LqrGainsConfig(Section):
    """``[controller.gains] method = "lqr"``: ``mu`` from LQR on (Lambda, Psi) with ``Q = diag(q_diagonal)``."""

    method: Literal["lqr"]
    q_diagonal: list[NonNegativeFloat]
    r_weight: PositiveFloat = 1.0


class PlaceGainsConfig(Section):
    """``[controller.gains] method = "place"``: ``mu`` placing the poles ``[[re, im], ...]`` (1/s)."""

    method: Literal["place"]
    poles: list[Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)]]


GainsConfig = Annotated[Union[GivenGainsConfig, LqrGainsConfig, PlaceGainsConfig], Field(discriminator="method")]


CONTROLLER_NAMES = ("proposed", "inverse-dynamics-pd", "smc", "smc-boundary-layer", "tde", "adrc", "fourier-adaptive")


class ControllerConfig(Section):
    """``[controller]``: which controller runs, and the paper's controller (eq. 11, 14, 16, 28, 32).

    ``a0``, ``a1`` also set the reference model (16) that every controller tracks; the gains of
    the other controllers are in ``[controllers.NAME]``.
    """

    kind: Literal["proposed", "inverse-dynamics-pd", "smc", "smc-boundary-layer", "tde", "adrc", "fourier-adaptive"] = "proposed"
    a0: PerJointPositive = 8000.0
    a1: PerJointPositive = 80.0
    alpha: Annotated[list[FiniteFloat], Field(min_length=1)] = Field(default_factory=lambda: [0.0])
    corrective: bool = True
    gains: GainsConfig = Field(default_factory=GivenGainsConfig)


class InverseDynamicsPDConfig(Section):
    """``[controllers.inverse-dynamics-pd]``: the paper's loops without the uncertainty model; ``integral_gain`` ki (1/s)."""

    integral_gain: NonNegativeFloat = 0.0


class SlidingModeConfig(Section):
    """``[controllers.smc]``: switching sliding-mode control with an explicit uncertainty bound.

    ``surface_slope`` lambda (1/s), ``bound`` K on |eta| (m/s^2), ``linear_gain`` (1/s).
    """

    surface_slope: PerJointPositive = SMC_DEFAULTS["surface_slope"]
    bound: PerJointNonNegative = SMC_DEFAULTS["bound"]
    linear_gain: NonNegativeFloat = SMC_DEFAULTS["linear_gain"]


class SlidingModeBoundaryLayerConfig(SlidingModeConfig):
    """``[controllers.smc-boundary-layer]``: as ``smc`` with sat(s / boundary_layer) (m/s) for sgn(s)."""

    boundary_layer: PositiveFloat = SMC_BOUNDARY_LAYER_DEFAULTS["boundary_layer"]


class TimeDelayConfig(Section):
    """``[controllers.tde]``: time-delay estimation; PD gains ``kp`` (1/s^2) and ``kd`` (1/s)."""

    kp: PositiveFloat = TDE_DEFAULTS["kp"]
    kd: PositiveFloat = TDE_DEFAULTS["kd"]


class AdrcConfig(Section):
    """``[controllers.adrc]``: linear ADRC; ``observer_bandwidth`` and ``controller_bandwidth`` (rad/s)."""

    observer_bandwidth: PositiveFloat = ADRC_DEFAULTS["observer_bandwidth"]
    controller_bandwidth: PositiveFloat = ADRC_DEFAULTS["controller_bandwidth"]


class FourierAdaptiveConfig(Section):
    """``[controllers.fourier-adaptive]``: Fourier-series uncertainty estimate with an adaptation law.

    ``surface_slope`` lambda and ``gain`` k (1/s), ``adaptation_rate`` gamma, ``leakage`` sigma
    (1/s), ``harmonics`` N and ``base_frequency`` w0 (rad/s); defaults: the controller's own.
    """

    surface_slope: PositiveFloat = _FOURIER_FIELDS["surface_slope"].default
    gain: PositiveFloat = _FOURIER_FIELDS["gain"].default
    adaptation_rate: NonNegativeFloat = _FOURIER_FIELDS["adaptation_rate"].default
    leakage: NonNegativeFloat = _FOURIER_FIELDS["leakage"].default
    harmonics: Annotated[int, Field(ge=1, le=50)] = _FOURIER_FIELDS["harmonics"].default
    base_frequency: PositiveFloat = _FOURIER_FIELDS["base_frequency"].default


class ControllersConfig(Section):
    """``[controllers.NAME]``: the gains of each baseline controller (documented, tuned defaults)."""

    inverse_dynamics_pd: InverseDynamicsPDConfig = Field(default_factory=InverseDynamicsPDConfig, alias="inverse-dynamics-pd")
    smc: SlidingModeConfig = Field(default_factory=SlidingModeConfig)
    smc_boundary_layer: SlidingModeBoundaryLayerConfig = Field(
        default_factory=SlidingModeBoundaryLayerConfig, alias="smc-boundary-layer"
    )
    tde: TimeDelayConfig = Field(default_factory=TimeDelayConfig)
    adrc: AdrcConfig = Field(default_factory=AdrcConfig)
    fourier_adaptive: FourierAdaptiveConfig = Field(default_factory=FourierAdaptiveConfig, alias="fourier-adaptive")


class CirclePathConfig(Section):
    """``[path] kind = "circle"``: centre (m), radius (m), angular rate (rad/s), phase (rad); eq. (40)."""

    kind: Literal["circle"] = "circle"
    center: Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)] = Field(default_factory=lambda: [0.35, 0.35])
    radius: PositiveFloat = 0.15
    angular_rate: FiniteFloat = math.pi
    phase: FiniteFloat = 0.0


class PointPathConfig(Section):
    """``[path] kind = "point"``: a fixed set point (m)."""

    kind: Literal["point"]
    target: Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)]


PathConfig = Annotated[Union[CirclePathConfig, PointPathConfig], Field(discriminator="kind")]


class InitialConfig(Section):
    """``[initial]``: the start state.

    By default the arm is at rest at the path's start, ``q`` from inverse kinematics with the
    chosen ``elbow`` branch; ``q`` (rad) overrides that. ``qd`` in rad/s, ``current`` in A (used
    only when the motors have inductance).
    """

    elbow: Literal["q2-positive", "q2-negative"] = "q2-positive"
    q: Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)] | None = None
    qd: Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)] = Field(default_factory=lambda: [0.0, 0.0])
    current: Annotated[list[FiniteFloat], Field(min_length=2, max_length=2)] = Field(default_factory=lambda: [0.0, 0.0])


class SimulationConfig(Section):
    """``[simulation]``: horizon (s), control rate (Hz), RK4 sub-steps, mode and limits."""

    duration: PositiveFloat = 10.0
    control_rate: PositiveFloat = 1000.0
    substeps: Annotated[int, Field(ge=1, le=100_000)] = 1
    control_mode: Literal["sampled", "continuous"] = "sampled"
    voltage_limit: PositiveFloat | None = None
    max_joint_speed: PositiveFloat = 100.0
    singularity_threshold: Annotated[float, Field(gt=0, lt=1)] = 1e-3
    computation_delay: bool = False


class SensorsConfig(Section):
    """``[sensors]``: what the controller measures; off by default (exact q and q').

    ``encoder_counts`` per joint revolution (quantised angles), ``position_noise`` (rad) and
    ``velocity_noise`` (rad/s) standard deviations of white noise, ``noise_seed``. A single run
    draws its noise from ``noise_seed``; each Monte Carlo trial draws its own from its trial seed
    (:func:`edrm.studies.trial_noise_seed`), so studies do not use ``noise_seed``.
    """

    encoder_counts: Annotated[int, Field(ge=1)] | None = None
    position_noise: NonNegativeFloat = 0.0
    velocity_noise: NonNegativeFloat = 0.0
    noise_seed: Annotated[int, Field(ge=0)] = 0


class DistributionConfig(Section):
    """One uncertain parameter of ``[uncertainty.parameters]``, as a factor on its scenario value.

    ``uniform``: the factor is uniform on ``[1 - spread, 1 + spread]`` (spread < 1, so that the
    parameter stays positive). ``normal``: the factor is normal with mean 1 and standard deviation
    ``spread``, truncated to ``[lower, upper]`` (defaults ``1 -/+ 3 spread``; lower must be > 0).
    """

    distribution: Literal["uniform", "normal"] = "uniform"
    spread: NonNegativeFloat = 0.3
    lower: PositiveFloat | None = None
    upper: PositiveFloat | None = None

    @model_validator(mode="after")
    def _keeps_parameter_positive(self) -> "DistributionConfig":
        if self.distribution == "uniform":
            if self.lower is not None or self.upper is not None:
                raise ValueError("lower and upper apply to the normal distribution; a uniform one is set by its spread")
            if self.spread >= 1.0:
                raise ValueError(f"spread {self.spread!r} is not allowed for a uniform factor: it must be < 1 so that the parameter stays positive")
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
    tie_kb_to_km: bool = False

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

    name: str = "paper"
    description: str = ""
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

    def with_(self, changes: dict[str, Any] | None = None, /, **sections: Any) -> "Scenario":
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
                raise ConfigError(f"with_(): {dotted!r} is not a key; keys are dotted strings such as 'simulation.duration'")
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

    def build(self) -> "BuiltScenario":
        """The model objects: plant, nominal model, controller, path, reference model, options."""
        from edrm.config._build import build_scenario

        return build_scenario(self)

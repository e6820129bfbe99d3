"""The design page's state without any web framework: settings in, validated scenario, run and messages out.

A :class:`DesignSession` holds the page's scenario as plain data (the TOML tables). Each control of the page
edits one dotted key of it through :meth:`DesignSession.set`; the change is validated by the config's own
rules, and only a valid scenario replaces the current one, so a wrong entry never stops the page: its message
is kept for the control until the next accepted change, after which every control shows the applied value
again. :meth:`DesignSession.run` then re-simulates on the compiled core. The Panel page (``_page.py``) only
draws what this module computes, so everything here is tested without a browser.
"""

from __future__ import annotations

import copy
import dataclasses
import time
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Final, Literal

import numpy as np

from edrm.config import Scenario
from edrm.errors import ConfigError, EdrmError, SimulationError

#: How a control reads and writes its key: a number, an optional number (empty: none), an integer, a
#: switch, a choice, comma-separated numbers, rows of them (``;`` between rows) or complex poles.
FieldKind = Literal["float", "optional-float", "int", "bool", "choice", "numbers", "rows", "poles"]

#: The virtual key of the robot preset: choosing one replaces every setting by the preset's.
PRESET_KEY = "preset"
#: The virtual key of the order p of the uncertainty model (28): the length of ``controller.alpha``.
ORDER_KEY = "controller.order"
#: The paper's controller (the one with the uncertainty model and the live analysis).
PROPOSED: Final = "proposed"
#: Each ``controller.gains.method`` and the key of the field it reads (the others are hidden).
GAINS_FIELDS = {
    "given": "controller.gains.mu",
    "place": "controller.gains.poles",
    "lqr": "controller.gains.q_diagonal",
}


@dataclass(frozen=True)
class Control:
    """One setting of the page: the scenario key it edits and how it is shown.

    Attributes
    ----------
    key : str
        Dotted scenario key (``"controller.a0"``), or :data:`PRESET_KEY` / :data:`ORDER_KEY`.
    label : str
        What the page calls it, with its unit.
    kind : FieldKind
        How the value is entered.
    choices : tuple of str
        The allowed values of a ``"choice"``.
    section : str
        The group of the page it belongs to.
    """

    key: str
    label: str
    kind: FieldKind
    choices: tuple[str, ...] = ()
    section: str = ""


@dataclass
class RunOutcome:
    """What one re-simulation gave: the result (partial where it stopped early), its metrics, timing and message.

    Attributes
    ----------
    number : int
        1 for the first run of the session, then one more per run.
    result : SimulationResult or None
        The logged run; None when the scenario could not be built.
    metrics : dict
        ``Metrics`` of the run as a dict (SI units, keys as in ``metrics.json``); empty without a result.
    elapsed_s : float
        Wall time of the simulation, s.
    message : str
        Empty for a complete run; otherwise why it stopped (time and reason) or could not start.
    """

    number: int
    result: Any
    metrics: dict[str, Any]
    elapsed_s: float
    message: str = ""


@dataclass
class DesignAnalysis:
    """The live analysis of the paper's controller (eq. 33-37) for the current gains.

    Attributes
    ----------
    eigenvalues : list of numpy.ndarray
        Per task axis, the eigenvalues of Lambda - Psi mu (1/s), shape (p + 2,).
    bound_factors : list of float
        Per task axis, 2 lambda_max(P) / lambda_min(Q) with Q = I: ||Z|| is ultimately below it times ||Xi||
        (eq. 37).
    axis_names : tuple of str
    message : str
        Why there is no analysis (an unstable design, for instance); empty otherwise.
    """

    eigenvalues: list[np.ndarray] = field(default_factory=list)
    bound_factors: list[float] = field(default_factory=list)
    axis_names: tuple[str, ...] = ()
    message: str = ""


def _get(data: dict[str, Any], key: str) -> Any:
    value: Any = data
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def _put(data: dict[str, Any], key: str, value: Any) -> None:
    parts = key.split(".")
    parent = data
    for part in parts[:-1]:
        parent = parent.setdefault(part, {})
    parent[parts[-1]] = value


def scenario_data(scenario: Scenario) -> dict[str, Any]:
    """The scenario as plain TOML tables (aliases as in a TOML file, unset optional values as None)."""
    return scenario.model_dump(mode="json", by_alias=True)


def _numbers(text: str) -> list[float]:
    return [float(part) for part in text.replace(";", ",").split(",") if part.strip()]


def parse_value(control: Control, raw: Any) -> Any:
    """The scenario value of what a control holds (text fields parsed); ConfigError naming the key if it cannot be.

    ``"numbers"``: ``"0, 1.5"`` -> ``[0.0, 1.5]`` (a single number stays a list); ``"rows"``: rows separated by
    ``;``, one row -> a flat list; ``"poles"``: ``"-116+173j, -116-173j, -43.6"`` -> ``[[re, im], ...]``.
    """
    if control.kind in ("numbers", "rows", "poles"):
        text = "" if raw is None else str(raw)
        try:
            if control.kind == "numbers":
                return _numbers(text)
            if control.kind == "rows":
                rows = [[float(v) for v in row.split(",") if v.strip()] for row in text.split(";") if row.strip()]
                return rows[0] if len(rows) == 1 else rows
            poles = [complex(part.replace(" ", "").replace("i", "j")) for part in text.split(",") if part.strip()]
            return [[pole.real, pole.imag] for pole in poles]
        except ValueError:
            allowed = {
                "numbers": "numbers separated by commas",
                "rows": "numbers separated by commas, rows (one per task axis) separated by ';'",
                "poles": "numbers such as -43.6 or -116.2+172.9j separated by commas, complex ones in conjugate pairs",
            }[control.kind]
            raise ConfigError(f"{control.key}: {text!r} is not allowed; {allowed} are required") from None
    if control.kind == "optional-float":
        return None if raw is None or raw == "" else raw
    return raw


def format_value(control: Control, value: Any) -> Any:
    """What a control shows for a scenario value: the inverse of :func:`parse_value`, to 10 significant digits."""
    if control.kind == "numbers":
        return ", ".join(f"{v:.10g}" for v in (value if isinstance(value, list) else [value]))
    if control.kind == "rows":
        rows = value if value and isinstance(value[0], list) else [value]
        return "; ".join(", ".join(f"{v:.10g}" for v in row) for row in rows)
    if control.kind == "poles":
        return ", ".join(_pole_text(complex(re, im)) for re, im in value)
    return value


def _pole_text(pole: complex) -> str:
    if pole.imag == 0:
        return f"{pole.real:.10g}"
    return f"{pole.real:.10g}{pole.imag:+.10g}j"


def error_keys(message: str) -> dict[str, str]:
    """The message of a ConfigError split by the key each line names (``"key: text"``), as ``{key: line}``.

    A line that names no key (or a message with one line and no key) is kept under ``""``.
    """
    lines = [line.strip().removeprefix("- ") for line in message.splitlines()]
    if len(lines) > 1 and lines[0].startswith("invalid scenario"):
        lines = lines[1:]
    found: dict[str, str] = {}
    for line in lines:
        key = line.split(":", 1)[0] if ":" in line else ""
        key = key if key and " " not in key else ""
        found[key] = f"{found[key]}\n{line}" if key in found else line
    return found


def controller_controls(scenario: Scenario) -> dict[str, list[Control]]:
    """Per baseline kind, a control for every gain of its ``[controllers.NAME]`` table (read from the schema)."""
    tables = scenario_data(scenario)["controllers"]
    controls: dict[str, list[Control]] = {}
    for name, table in tables.items():
        entries = []
        for gain, value in table.items():
            kind: FieldKind = "bool" if isinstance(value, bool) else "int" if isinstance(value, int) else "float"
            entries.append(Control(f"controllers.{name}.{gain}", gain.replace("_", " "), kind, section=name))
        controls[name] = entries
    return controls


def page_controls(scenario: Scenario) -> list[Control]:
    """Every control of the page for this scenario (its nominal factors and baseline gains depend on it)."""
    from edrm.config._schema import ControllerConfig
    from edrm.control._registry import controller_names, entry_point_names
    from edrm.scenarios import PRESETS

    # built-in kinds and installed entry points only: the page never imports a module typed into it (a scenario
    # given on the command line keeps its own kind, which its author chose)
    kinds = tuple(dict.fromkeys((*controller_names(), *entry_point_names(), scenario.controller.kind)))
    anti_windup_choices = typing.get_args(ControllerConfig.model_fields["anti_windup"].annotation)
    controls = [
        Control(PRESET_KEY, "robot preset", "choice", tuple(PRESETS), "scenario"),
        Control("controller.kind", "controller", "choice", kinds, "controller"),
        Control("controller.a0", "a0 (1/s²)", "float", section="controller"),
        Control("controller.a1", "a1 (1/s)", "float", section="controller"),
        Control(ORDER_KEY, "order p of the uncertainty model", "int", section=PROPOSED),
        Control("controller.alpha", "alpha_1 … alpha_p", "numbers", section=PROPOSED),
        Control("controller.corrective", "corrective term (32) on", "bool", section=PROPOSED),
        Control("controller.gains.method", "gains from", "choice", tuple(GAINS_FIELDS), PROPOSED),
        Control(GAINS_FIELDS["given"], "mu (p + 2 per axis; rows by ';')", "rows", section=PROPOSED),
        Control(GAINS_FIELDS["place"], "poles of Λ − Ψμ (1/s)", "poles", section=PROPOSED),
        Control(GAINS_FIELDS["lqr"], "LQR diag(Q), p + 2 numbers", "numbers", section=PROPOSED),
    ]
    for name in scenario_data(scenario)["nominal"]["factors"]:
        controls.append(
            Control(f"nominal.factors.{name}", f"nominal {name} (factor of true)", "float", section="model")
        )
    controls += [
        Control("payload.mass", "payload mass (kg)", "float", section="model"),
        Control("motors.L", "armature inductance L (H)", "float", section="model"),
        Control("simulation.voltage_limit", "voltage limit (V, empty: none)", "optional-float", section="drive"),
        Control("controller.anti_windup", "anti-windup", "choice", anti_windup_choices, "drive"),
        Control("simulation.control_rate", "control rate (Hz)", "float", section="sampling"),
        Control("simulation.duration", "duration (s)", "float", section="sampling"),
        Control("sensors.position_noise", "position noise (rad, std)", "float", section="sampling"),
        Control("sensors.velocity_noise", "velocity noise (rad/s, std)", "float", section="sampling"),
        Control("simulation.computation_delay", "one-sample computation delay", "bool", section="sampling"),
    ]
    for entries in controller_controls(scenario).values():
        controls += entries
    return controls


class DesignSession:
    """The page's scenario, edited one key at a time, with the latest run and the live analysis.

    Parameters
    ----------
    scenario : Scenario
        Where the page starts.
    """

    def __init__(self, scenario: Scenario) -> None:
        if not isinstance(scenario, Scenario):
            raise ConfigError(f"scenario: a Scenario is required, got {type(scenario).__name__}")
        self.preset = scenario.name
        self._load(scenario)
        self.runs = 0

    def _load(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.data = scenario_data(scenario)
        self.controls = page_controls(scenario)
        #: the message of each control whose last entry was refused, by key
        self.errors: dict[str, str] = {}

    def control(self, key: str) -> Control:
        """The control of ``key``; ConfigError listing the keys for an unknown one."""
        for control in self.controls:
            if control.key == key:
                return control
        raise ConfigError(
            f"key: {key!r} is not a control of this page; allowed: {', '.join(c.key for c in self.controls)}"
        )

    def value(self, key: str) -> Any:
        """What the control of ``key`` shows for the current scenario."""
        control = self.control(key)
        if key == PRESET_KEY:
            return self.preset
        if key == ORDER_KEY:
            return len(self.data["controller"]["alpha"])
        raw = _get(self.data, key)
        if raw is None:  # an optional value left out (empty field), or a field of another gains method
            return format_value(control, []) if control.kind in ("numbers", "rows", "poles") else None
        if control.kind == "float" and isinstance(raw, list):
            return raw[0]  # a per-axis value: the page edits all axes at once
        return format_value(control, raw)

    @property
    def kind(self) -> str:
        """The controller that runs (``controller.kind``)."""
        return str(self.scenario.controller.kind)

    def set(self, key: str, raw: Any) -> bool:
        """Apply what the control of ``key`` now holds; True if the scenario changed.

        A refused entry leaves the scenario as it was and keeps the config's message in :attr:`errors` under the
        control's key (and under any other control the message names); an accepted one clears every message.
        """
        control = self.control(key)
        if key == PRESET_KEY:
            return self._choose_preset(str(raw))
        try:
            data = copy.deepcopy(self.data)
            if key == ORDER_KEY:
                self._resize_order(data, raw)
            elif key == "controller.gains.method":
                self._switch_gains(data, str(raw))
            elif key == "controller.alpha":  # another length is another order p: the gains follow, as for p
                alpha = parse_value(control, raw)
                if alpha and len(alpha) != len(data["controller"]["alpha"]):
                    self._resize_order(data, len(alpha))
                data["controller"]["alpha"] = alpha
            else:
                _put(data, key, parse_value(control, raw))
            scenario = self._validated(data)
        except ConfigError as error:
            self._refuse(key, str(error))
            return False
        self.scenario, self.data = scenario, scenario_data(scenario)
        self.errors = {}
        return True

    def _validated(self, data: dict[str, Any]) -> Scenario:
        from edrm.config._errors import validate_scenario_data

        scenario = validate_scenario_data(data, source="page")
        scenario.build()  # the errors only a built scenario finds (an unstable design, a mu of the wrong size)
        return scenario

    def _refuse(self, key: str, message: str) -> None:
        by_key = error_keys(message)
        keys = [c.key for c in self.controls]
        self.errors = {}
        for named, line in by_key.items():
            owner = next((k for k in keys if named and (named == k or named.startswith(k + "."))), None)
            target = owner if owner is not None else key
            self.errors[target] = f"{self.errors[target]}\n{line}" if target in self.errors else line
        # the field just edited always says why (the line may also stand by the field it names)
        self.errors.setdefault(key, message.splitlines()[-1].strip().removeprefix("- "))

    def _choose_preset(self, name: str) -> bool:
        from edrm.scenarios import PRESETS, preset

        if name not in PRESETS:
            self._refuse(PRESET_KEY, f"preset: {name!r} is not allowed; one of {', '.join(PRESETS)} is required")
            return False
        try:
            scenario = preset(name)
        except EdrmError as error:  # a URDF preset without the urdf extra installed, for instance
            self._refuse(PRESET_KEY, str(error))
            return False
        self.preset = name
        self._load(scenario)
        return True

    def _resize_order(self, data: dict[str, Any], raw: Any) -> None:
        """Order p: alpha padded with zeros or cut; the gains keep their design, with p + 2 poles or gains."""
        if isinstance(raw, bool) or not isinstance(raw, int | float) or raw != int(raw) or not 1 <= raw <= 6:
            raise ConfigError(f"{ORDER_KEY}: {raw!r} is not allowed; an integer from 1 to 6 is required")
        order = int(raw)
        alpha = list(data["controller"]["alpha"])
        data["controller"]["alpha"] = (alpha + [0.0] * order)[:order]
        gains = data["controller"]["gains"]
        if gains["method"] == "lqr":
            gains["q_diagonal"] = (list(gains["q_diagonal"]) + [1.0] * (order + 2))[: order + 2]
            return
        # given or place: place p + 2 poles, the current ones with the extra ones real, at the slowest real part
        current = self.analysis().eigenvalues
        if not current:
            raise ConfigError(f"{ORDER_KEY}: changing p needs a stable current design (set the poles first)")
        poles = sorted(current[0], key=lambda pole: (abs(pole.real), pole.imag))
        extra = [complex(-min(abs(p.real) for p in poles), 0.0)] * max(0, order + 2 - len(poles))
        kept = self._drop_poles(poles, len(poles) - (order + 2)) if len(poles) > order + 2 else poles
        data["controller"]["gains"] = {"method": "place", "poles": [[p.real, p.imag] for p in [*kept, *extra]]}

    @staticmethod
    def _drop_poles(poles: list[complex], count: int) -> list[complex]:
        """``poles`` without ``count`` of them: real ones first (the fastest), then a conjugate pair at a time."""
        kept = list(poles)
        while count > 0:
            real = [p for p in kept if p.imag == 0]
            if real:
                kept.remove(max(real, key=lambda p: abs(p.real)))
                count -= 1
            else:  # only pairs left: drop the fastest pair, add back its real part if one pole too many goes
                pair = max(kept, key=lambda p: abs(p))
                kept = [p for p in kept if p not in (pair, pair.conjugate())]
                if count == 1:
                    kept.append(complex(pair.real, 0.0))
                count -= 2
        return kept

    def _switch_gains(self, data: dict[str, Any], method: str) -> None:
        """Another ``controller.gains.method``, starting from the current design (same mu, same poles)."""
        if method not in GAINS_FIELDS:
            raise ConfigError(
                f"controller.gains.method: {method!r} is not allowed; one of {', '.join(GAINS_FIELDS)} is required"
            )
        order = len(data["controller"]["alpha"])
        if method == "lqr":
            data["controller"]["gains"] = {"method": "lqr", "q_diagonal": [1.0] * (order + 2), "r_weight": 1.0}
        elif method == "place":
            current = self.analysis().eigenvalues
            poles = current[0] if current else np.full(order + 2, -50.0)
            data["controller"]["gains"] = {"method": "place", "poles": [[p.real, p.imag] for p in np.asarray(poles)]}
        else:
            mu = self._current_mu()
            rows = mu.tolist()
            data["controller"]["gains"] = {"method": "given", "mu": rows[0] if np.allclose(mu, mu[0]) else rows}

    def _current_mu(self) -> np.ndarray:
        from edrm.config._build import build_controller

        built = self.scenario.build()
        proposed = build_controller(self.scenario, PROPOSED, nominal=built.nominal, options=built.options)
        return np.atleast_2d(proposed.mu)

    def analysis(self) -> DesignAnalysis:
        """Eigenvalues of Lambda - Psi mu and the bound factor of eq. (37) for the current gains, per task axis."""
        from edrm import analyze
        from edrm.config._build import build_arm

        try:
            axes = analyze(self.scenario)
        except ConfigError as error:
            return DesignAnalysis(message=str(error))
        return DesignAnalysis(
            eigenvalues=[np.asarray(axis.eigenvalues) for axis in axes],
            bound_factors=[float(axis.ultimate_bound_factor) for axis in axes],
            axis_names=tuple(build_arm(self.scenario).task_axis_names),
        )

    def run(self) -> RunOutcome:
        """Re-simulate the current scenario (``edrm.simulate``); a run that stops early keeps what it logged."""
        from edrm import simulate

        self.runs += 1
        started = time.perf_counter()
        try:
            result = simulate(self.scenario)
            message = ""
        except SimulationError as error:
            result, message = error.partial_result, f"the run stopped: {error.reason} at t = {error.time:.6g} s"
        except EdrmError as error:
            return RunOutcome(self.runs, None, {}, time.perf_counter() - started, str(error))
        elapsed = time.perf_counter() - started
        metrics = dataclasses.asdict(result.metrics()) if result is not None else {}
        return RunOutcome(self.runs, result, metrics, elapsed, message)

    def monte_carlo(self, trials: int, *, seed: int = 0, progress: Callable[[int, int], None] | None = None) -> Any:
        """A Monte Carlo study of the current scenario in this process (``edrm.monte_carlo``, ``workers=1``)."""
        from edrm import monte_carlo

        return monte_carlo(self.scenario, trials=trials, seed=seed, workers=1, progress=progress)

    def toml(self) -> str:
        """The current scenario as TOML, as ``edrm run`` reads it."""
        from edrm.config._toml import scenario_to_toml

        return scenario_to_toml(self.scenario)


__all__ = [
    "GAINS_FIELDS",
    "ORDER_KEY",
    "PRESET_KEY",
    "Control",
    "DesignAnalysis",
    "DesignSession",
    "RunOutcome",
    "controller_controls",
    "error_keys",
    "format_value",
    "page_controls",
    "parse_value",
]

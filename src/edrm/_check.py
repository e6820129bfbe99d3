"""A conformance check for controller authors: whether a kind keeps the contract edrm's simulators rely on.

:func:`check_controller` runs a controller kind (built in, an installed entry point, ``"module:ClassName"`` or a
:class:`~edrm.control.ControlLaw` subclass) through a short scenario and records one result per check, in this
order (``edrm check-controller KIND`` prints them):

``imports``
    The kind resolves: a built-in kind, or a ``ControlLaw`` subclass with its ``voltages`` function.
``parameters``
    A law's default ``Parameters()`` validate (and the scenario's ``[controller.parameters]``, where it gives
    some), and ``gains`` packs them as a tuple of floats and float arrays.
``state``
    ``state_size`` is an int >= 0; ``initial_state`` has shape ``(state_size,)`` and is finite.
``first sample``
    One evaluation at t = 0 on the scenario's initial joint state (readable path): one finite voltage per joint,
    and a finite state one period later.
``no mutation``
    The evaluation (and a law's ``voltages`` and ``update`` themselves) leave every array they read unchanged:
    the joint state, the view, the reference and the state (a law may write its own scratch arrays in ``gains``).
``deterministic``
    Two readable runs of ``duration`` s give identical voltages, joint angles and controller states.
``pickles``
    The built controller and the scenario round-trip through :mod:`pickle` (what a study's workers receive).
``search space``
    The kind's search space builds (a :class:`~edrm.control.TunedGain` with ``lower >= upper`` raises), its gains
    have ``lower < upper``, and its keys resolve: ``space.current(scenario)`` works and the scenario with the
    middle of every range builds.
``compiled = readable``
    A law's ``voltages`` and ``update`` compile with numba on their own (a second or so: a failure names the
    function, numba's reason, the file, line and source line); then the compiled loop and the readable
    simulator run ``duration`` s and agree to 1e-9 relative in u and q. The loop compiles for about a minute the
    first time a law runs compiled, so it is compiled only for a controller that passes every other check.

No check raises for the controller's fault: a failure is recorded with the reason (an exception's type and first
line, with the line of the law's file it came from). A check that does not apply is recorded as passed with a
detail starting ``"skipped:"`` (a law-only check of a built-in kind, a scenario without a compiled path, a check
that needs one that failed).
"""

from __future__ import annotations

import math
import os
import pickle
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from edrm.control._law import _plain
from edrm.errors import ConfigError
from edrm.simulation._law_core import ANSI_ESCAPES, compile_error_summary, law_file, voltages_problem

if TYPE_CHECKING:
    from edrm.config import BuiltScenario, Scenario
    from edrm.control._base import ReferenceSample
    from edrm.simulation import SimulationResult

#: The checks, in the order they run and are reported.
CHECK_NAMES: tuple[str, ...] = (
    "imports", "parameters", "state", "first sample", "no mutation", "deterministic", "pickles", "search space",
    "compiled = readable",
)  # fmt: skip

#: The default scenario: a URDF arm, on which a law has a compiled path.
DEFAULT_SCENARIO = "ur5-position"

#: How closely the compiled loop must follow the readable simulator, relative to the largest |u| and |q| (>= 1).
TOLERANCE = 1e-9


@dataclass(frozen=True)
class ControllerCheck:
    """The outcome of :func:`check_controller`: one ``(name, passed, detail)`` per check.

    Attributes
    ----------
    kind : str
        The kind checked (``controller.kind``; ``"module:ClassName"`` for a class).
    checks : tuple of (str, bool, str)
        Each check's name (:data:`CHECK_NAMES`, in that order), whether it passed, and what it found. A check
        that did not apply passed, with a detail starting ``"skipped:"``.
    scenario : str
        The name of the scenario the checks ran on.
    duration : float
        The simulated seconds of the runs compared, s.
    """

    kind: str
    checks: tuple[tuple[str, bool, str], ...]
    scenario: str = ""
    duration: float = 0.0

    @property
    def passed(self) -> bool:
        """Whether every check passed."""
        return all(passed for _, passed, _ in self.checks)

    @property
    def failed(self) -> tuple[str, ...]:
        """The names of the checks that failed, in order."""
        return tuple(name for name, passed, _ in self.checks if not passed)

    def detail(self, name: str) -> str:
        """What the check ``name`` found."""
        for check, _, detail in self.checks:
            if check == name:
                return detail
        raise KeyError(f"{name!r} is not a check; checks: {', '.join(check for check, _, _ in self.checks)}")

    def report(self) -> str:
        """A readable table: a title, one line per check (PASS, FAIL or SKIP, its name, its detail), a summary."""
        width = max((len(name) for name, _, _ in self.checks), default=0)
        on = f" on {self.scenario}" if self.scenario else ""
        lines = [f"check-controller {self.kind}{on} ({self.duration:g} s)"]
        for name, passed, detail in self.checks:
            lines.append(f"  {check_status(passed, detail):4}  {name:{width}}  {detail}")
        lines.append(self.summary())
        return "\n".join(lines)

    def summary(self) -> str:
        """One line: all passed, or how many and which failed."""
        if self.passed:
            return f"all {len(self.checks)} checks passed"
        return f"{len(self.failed)} of {len(self.checks)} checks failed: {', '.join(self.failed)}"


def check_status(passed: bool, detail: str) -> str:
    """``"PASS"``, ``"FAIL"`` or ``"SKIP"`` (passed, with a detail starting ``"skipped:"``)."""
    if not passed:
        return "FAIL"
    return "SKIP" if detail.startswith("skipped:") else "PASS"


def check_controller(
    kind_or_class: str | type, *, scenario: Scenario | str | None = None, duration: float = 0.05
) -> ControllerCheck:
    """Run a controller kind through the checks of edrm's controller contract (a controller author's first test).

    Parameters
    ----------
    kind_or_class : str or type
        A kind as ``controller.kind`` names it (a built-in name such as ``"tde"``, an installed entry point,
        ``"package.module:ClassName"``, which imports that module and so runs its code), or a
        :class:`~edrm.control.ControlLaw` subclass defined at the top level of an importable module.
    scenario : Scenario or str, optional
        What to run it on, a scenario or a preset name (default ``"ur5-position"``, a URDF arm: a law runs
        compiled there). ``controller.kind`` is set to the kind; a built-in kind keeps the scenario's gains
        (``[controllers.NAME]``), a law the scenario's ``[controller.parameters]`` only where the scenario
        already names that law.
    duration : float
        Simulated seconds of the runs compared (default 0.05 s), at least two control periods.

    Returns
    -------
    ControllerCheck
        One ``(name, passed, detail)`` per check, in this order: ``imports`` (the kind resolves), ``parameters``
        (a law's defaults validate and ``gains`` packs them), ``state`` (``state_size`` and ``initial_state``
        agree, finite), ``first sample`` (finite voltages, one per joint, at t = 0), ``no mutation`` (no array
        the controller reads changes), ``deterministic`` (two readable runs are identical), ``pickles`` (the
        controller and the scenario), ``search space`` (bounds ``lower < upper``, keys that resolve) and
        ``compiled = readable`` (a law's functions compile with numba; the compiled loop agrees with the
        readable simulator to 1e-9 relative). The loop, about a minute of compiling the first time, is run only
        for a controller that passes every other check. A check that does not apply passes with a detail
        starting ``"skipped:"``. The command line page (``edrm check-controller``) says what each check needs.

    Raises
    ------
    ConfigError
        Only for bad arguments: a scenario that is not one (or whose arm does not build), a duration that is not
        at least two control periods, or ``kind_or_class`` neither a string nor a class. A kind that does not
        resolve is a failed ``imports`` check.
    """
    base = _base_scenario(scenario, duration)
    return _Checker(base, duration).run(kind_or_class)


def _base_scenario(scenario: Scenario | str | None, duration: float) -> Scenario:
    from edrm.config import Scenario
    from edrm.config._build import build_arm
    from edrm.scenarios import preset

    if scenario is None:
        scenario = DEFAULT_SCENARIO
    if isinstance(scenario, str):
        scenario = preset(scenario)
    if not isinstance(scenario, Scenario):
        raise ConfigError(
            f"scenario: {type(scenario).__name__} is not allowed; a Scenario or a preset name is required"
        )
    if isinstance(duration, bool) or not isinstance(duration, int | float) or not math.isfinite(duration):
        raise ConfigError(f"duration: {duration!r} is not allowed; a finite number of seconds > 0 is required")
    periods = round(float(duration) * scenario.simulation.control_rate)
    if periods < 2:
        shortest = 2.0 / scenario.simulation.control_rate
        raise ConfigError(
            f"duration: {duration!r} is not allowed; at least two control periods ({shortest:g} s at "
            f"{scenario.simulation.control_rate:g} Hz) are required"
        )
    scenario = scenario.with_({"simulation.duration": float(duration)})
    build_arm(scenario)  # an arm that does not build is the scenario's fault, not the controller's
    return scenario


# -- the checks ---------------------------------------------------------------------------------------------------


class _Checker:
    """The checks of one kind on one scenario, recorded in :data:`CHECK_NAMES`'s order."""

    def __init__(self, base: Scenario, duration: float) -> None:
        self.base = base
        self.duration = float(duration)
        self.results: dict[str, tuple[bool, str]] = {}
        self.name = ""
        self.kind: Any = None
        self.law: Any = None
        self.scenario: Scenario = base
        self.built: BuiltScenario | None = None
        self.parameters: Any = None
        self.runs: list[SimulationResult] = []

    # recording

    def record(self, name: str, passed: bool, detail: str) -> None:
        self.results[name] = (bool(passed), detail)

    def skip(self, names: tuple[str, ...] | list[str], why: str) -> None:
        for name in names:
            if name not in self.results:
                self.record(name, True, f"skipped: {why}")

    def ok(self, *names: str) -> bool:
        return all(self.results.get(name, (False, ""))[0] for name in names)

    def raised(self, name: str, detail: str) -> None:
        """A check whose call raised: failed, or skipped where ``first sample`` failed already (the same call)."""
        if "first sample" in self.results and not self.ok("first sample"):
            self.skip((name,), "needs 'first sample' to pass")
        else:
            self.record(name, False, detail)

    def any_failed(self) -> bool:
        return not all(passed for passed, _ in self.results.values())

    def outcome(self) -> ControllerCheck:
        self.skip(CHECK_NAMES, "not run")
        checks = tuple((name, *self.results[name]) for name in CHECK_NAMES)
        return ControllerCheck(self.name, checks, scenario=self.base.name, duration=self.duration)

    # the run

    def run(self, kind_or_class: str | type) -> ControllerCheck:
        if not self.imports(kind_or_class):
            self.skip(CHECK_NAMES, "the kind does not resolve")
            return self.outcome()
        law = self.law is not None
        same = self.base.controller.kind == self.name  # the scenario's own parameters are this law's
        arm = _arm(self.base)
        m, n = arm.n_task, arm.n_joints
        if law:
            self.law_parameters(m, n, dict(self.base.controller.parameters) if same else {})
            if self.parameters is None:  # nothing can be built from parameters that do not validate
                self.skip(CHECK_NAMES, "needs 'parameters' to pass")
                return self.outcome()
        try:
            self.scenario = self.base.with_(
                {"controller.kind": self.name} if same else {"controller.kind": self.name, "controller.parameters": {}}
            )
        except ConfigError as error:
            self.record("parameters", False, f"the scenario with controller.kind = {self.name!r}: {error}")
            self.skip(CHECK_NAMES, "needs 'parameters' to pass")
            return self.outcome()
        if law:
            self.law_state(m, n)
        else:
            self.record("parameters", True, "skipped: built in (its gains are [controllers.NAME] of the scenario)")
        self.build()
        ready = False
        if self.built is None:
            self.skip(("state", "no mutation", "deterministic", "pickles", "compiled = readable"),
                      "the controller does not build")  # fmt: skip
        else:
            if not law:
                self.controller_state()
            ready = self.ok("state")
            if ready:
                reference = _first_reference(self.built)
                self.first_sample(reference)
                self.no_mutation(reference)
                if self.ok("first sample"):
                    self.deterministic()
                else:
                    self.skip(("deterministic",), "needs 'first sample' to pass")
            else:
                self.skip(("first sample", "no mutation", "deterministic"), "needs 'state' to pass")
            self.pickles()
        self.search_space()
        if ready:
            self.compiled()
        self.skip(("compiled = readable",), "needs 'state' to pass")
        return self.outcome()

    # imports

    def imports(self, kind_or_class: str | type) -> bool:
        from edrm.control._law import ControlLaw
        from edrm.control._registry import ControllerKind, resolve_kind

        if isinstance(kind_or_class, type):
            cls = kind_or_class
            self.name = f"{cls.__module__}:{cls.__qualname__}"
            if not issubclass(cls, ControlLaw):
                self.record("imports", False, f"{cls.__qualname__} is not a subclass of edrm.control.ControlLaw")
                return False
            if "<locals>" in cls.__qualname__:
                self.record(
                    "imports", False,
                    f"{cls.__qualname__} is defined inside a function; a law is named by 'module:ClassName' (in "
                    "scenarios, pickles and worker processes), so define it at the top level of a module",
                )  # fmt: skip
                return False
        elif isinstance(kind_or_class, str):
            self.name = kind_or_class
        else:
            raise ConfigError(
                f"kind_or_class: {kind_or_class!r} is not allowed; a controller kind (str) or a ControlLaw "
                "subclass is required"
            )
        try:
            kind = resolve_kind(self.name)
        except ConfigError as error:
            self.record("imports", False, str(error))
            return False
        except Exception as error:  # an entry point that does not load: the user's package
            self.record("imports", False, _failure(error))
            return False
        if isinstance(kind, ControllerKind):
            self.kind = kind
            self.record("imports", True, f"built in ({kind.module})")
            return True
        if isinstance(kind_or_class, type) and kind.law is not kind_or_class:
            self.record(
                "imports", False,
                f"{self.name!r} names another class than the one given (was its module reloaded, or the class "
                "replaced after its definition?); edrm imports a law by its module and name",
            )  # fmt: skip
            return False
        law: Any = kind.law
        self.kind, self.law = kind, law
        where = " (in __main__: a study's spawned workers cannot import it)" if law.__module__ == "__main__" else ""
        functions = "voltages and update" if law.update is not ControlLaw.update else "voltages (update: the default)"
        self.record("imports", True, f"a ControlLaw with {functions}, from {_module_file(law)}{where}")
        return True

    # parameters and state (a law's class methods, before anything is built)

    def law_parameters(self, m: int, n: int, given: dict[str, Any]) -> None:
        from edrm.control._law import law_parameters

        law, name = self.law, self.name
        try:
            defaults = law_parameters(law, {}, name)
        except Exception as error:
            self.record("parameters", False, f"the defaults do not validate: {_failure(error, law)}")
            return
        parameters = defaults
        if given:
            try:
                parameters = law_parameters(law, given, name)
            except Exception as error:
                self.record("parameters", False, f"the scenario's [controller.parameters]: {_failure(error, law)}")
                return
        period = 1.0 / self.base.simulation.control_rate
        try:
            gains = law.gains(parameters, m, n, period)
        except Exception as error:
            self.record("parameters", False, f"gains(parameters, m={m}, n={n}, period) failed: {_failure(error, law)}")
            return
        problem = _gains_problem(gains)
        if problem is not None:
            self.record("parameters", False, f"gains(...) returned {problem}")
            return
        self.parameters = parameters
        fields = ", ".join(f"{key}={value!r}" for key, value in parameters.model_dump().items())
        source = "the scenario's" if given else "defaults"
        self.record("parameters", True, f"{source} valid ({fields or 'none'}); gains: {_gains_text(gains)}")

    def law_state(self, m: int, n: int) -> None:
        law = self.law
        try:
            size = law.state_size(self.parameters, m, n)
        except Exception as error:
            self.record("state", False, f"state_size(parameters, m={m}, n={n}) failed: {_failure(error, law)}")
            return
        if isinstance(size, bool) or not isinstance(size, int | np.integer):
            self.record(
                "state", False, f"state_size returned {size!r} ({type(size).__name__}); an int >= 0 is required"
            )
            return
        if size < 0:
            self.record("state", False, f"state_size returned {int(size)}; an int >= 0 is required")
            return
        try:
            initial = law.initial_state(self.parameters, m, n)
        except Exception as error:
            self.record("state", False, f"initial_state(parameters, m={m}, n={n}) failed: {_failure(error, law)}")
            return
        self.record("state", *_state_problem(initial, int(size), "initial_state"))

    def controller_state(self) -> None:
        """A built-in controller's ``n_states`` and ``initial_state()``."""
        assert self.built is not None
        controller = self.built.controller
        try:
            size = controller.n_states
            initial = controller.initial_state()
        except Exception as error:
            self.record("state", False, _failure(error))
            return
        if isinstance(size, bool) or not isinstance(size, int | np.integer) or size < 0:
            self.record("state", False, f"n_states is {size!r}; an int >= 0 is required")
            return
        self.record("state", *_state_problem(initial, int(size), "initial_state()"))

    # the built controller

    def build(self) -> None:
        try:
            self.built = self.scenario.build()
        except Exception as error:
            self.record(
                "first sample", False,
                f"the scenario does not build with controller {self.name!r}: {_failure(error, self.law)}",
            )  # fmt: skip

    def first_sample(self, reference: ReferenceSample) -> None:
        assert self.built is not None
        built = self.built
        controller = built.controller
        n = built.plant.n_joints
        q, qd = built.initial_state[:n].copy(), built.initial_state[n : 2 * n].copy()
        try:
            state = controller.initial_state()
            evaluation = controller.evaluate(0.0, q, qd, reference, state)
        except Exception as error:
            self.record("first sample", False, f"evaluate at t = 0 failed: {_failure(error, self.law)}")
            return
        voltages = np.asarray(evaluation.voltages)
        problem = voltages_problem(voltages, built.plant.arm.joint_names)
        if problem is not None:
            self.record("first sample", False, problem)
            return
        size = int(controller.n_states)
        state_text = ""
        if size:
            try:
                next_state = np.asarray(controller.sampled_update(state, evaluation, built.options.period))
            except Exception as error:
                self.record("first sample", False, f"the state's update failed: {_failure(error, self.law)}")
                return
            if next_state.shape != (size,):
                self.record(
                    "first sample", False, f"the updated state has shape {next_state.shape}; ({size},) is required"
                )
                return
            bad = _first_nonfinite(next_state)
            if bad is not None:
                self.record(
                    "first sample", False,
                    f"the state one period later has state[{bad}] = {float(next_state[bad])!r}; it must be finite",
                )  # fmt: skip
                return
            state_text = f"; the state one period later is finite ({size} entries)"
        self.record("first sample", True, f"u(0) = {_vector_text(voltages)} V{state_text}")

    def no_mutation(self, reference: ReferenceSample) -> None:
        if self.law is not None:  # the law's own functions (LawController.evaluate passes their arguments on)
            self.law_functions_unchanged(reference)
            return
        assert self.built is not None
        built = self.built
        controller = built.controller
        n = built.plant.n_joints
        try:
            state = controller.initial_state()
            arrays = {
                "q": built.initial_state[:n].copy(), "qd": built.initial_state[n : 2 * n].copy(),
                **{f"reference.{key}": np.array(value, dtype=float) for key, value in reference._asdict().items()},
                "state": np.array(state, dtype=float),
            }  # fmt: skip
            before = {key: value.copy() for key, value in arrays.items()}
            given = type(reference)(*(arrays[f"reference.{key}"] for key in reference._fields))
            controller.evaluate(0.0, arrays["q"], arrays["qd"], given, arrays["state"])
        except Exception as error:
            self.raised("no mutation", f"evaluate at t = 0 failed: {_failure(error, self.law)}")
            return
        changed = _changes(before, arrays)
        if changed:
            self.record("no mutation", False, f"evaluate changed its arguments: {changed}")
            return
        self.record("no mutation", True, "evaluate leaves q, q', the reference and the state unchanged")

    def law_functions_unchanged(self, reference: ReferenceSample) -> None:
        from edrm.control._law import nominal_view, reference_view

        assert self.built is not None
        built = self.built
        controller: Any = built.controller
        n = built.plant.n_joints
        law = self.law
        try:
            view = nominal_view(
                controller.model, 0.0, built.initial_state[:n].copy(), built.initial_state[n : 2 * n].copy()
            )
            target = reference_view(reference)
            arrays: dict[str, np.ndarray] = {
                **{f"view.{key}": np.array(value) for key, value in view._asdict().items()},
                **{f"reference.{key}": np.array(value) for key, value in target._asdict().items()},
                "state": np.array(controller.initial_state(), dtype=float),
            }
        except Exception as error:
            self.record("no mutation", False, _failure(error, law))
            return
        view = type(view)(*(arrays[f"view.{key}"] for key in view._fields))
        target = type(target)(*(arrays[f"reference.{key}"] for key in target._fields))
        before = {key: value.copy() for key, value in arrays.items()}
        out = np.zeros(n)
        try:
            _plain(law.voltages)(controller.gains, 0.0, view, target, arrays["state"], out)
        except Exception as error:
            self.raised("no mutation", f"{law.__qualname__}.voltages failed: {_failure(error, law)}")
            return
        changed = _changes(before, arrays)
        if changed:
            self.record(
                "no mutation", False,
                f"voltages changed {changed}; a law writes only `out` (and scratch arrays of its own in gains)",
            )  # fmt: skip
            return
        arrays["voltages"], arrays["applied"] = out.copy(), out.copy()
        before = {key: value.copy() for key, value in arrays.items()}
        next_state = np.zeros(arrays["state"].size)
        try:
            _plain(law.update)(
                controller.gains, 0.0, float(built.options.period), view, target, arrays["state"], arrays["voltages"],
                arrays["applied"], False, next_state,
            )  # fmt: skip
        except Exception as error:
            self.raised("no mutation", f"{law.__qualname__}.update failed: {_failure(error, law)}")
            return
        changed = _changes(before, arrays)
        if changed:
            self.record(
                "no mutation", False,
                f"update changed {changed}; a law's update writes only `next_state` (and scratch arrays in gains)",
            )  # fmt: skip
            return
        self.record("no mutation", True, "voltages and update leave the view, the reference and the state unchanged")

    def readable_run(self) -> SimulationResult:
        from edrm.simulation import simulate_closed_loop

        assert self.built is not None
        return simulate_closed_loop(**_arguments(self.built), name=self.name, engine="readable")

    def deterministic(self) -> None:
        runs: list[SimulationResult] = []
        for _ in range(2):
            try:
                runs.append(self.readable_run())
            except Exception as error:
                self.record(
                    "deterministic", False, f"a readable run of {self.duration:g} s failed: {_failure(error, self.law)}"
                )
                return
        first, second = runs
        for label, a, b in (("u", first.u, second.u), ("q", first.q, second.q),
                            ("the controller state", first.controller_state, second.controller_state)):  # fmt: skip
            if a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
                self.record(
                    "deterministic", False,
                    f"two readable runs differ in {label}{_first_difference(first.t, a, b)}; a controller keeps its "
                    "memory in its state vector and draws no random numbers of its own",
                )  # fmt: skip
                return
        self.runs = runs
        self.record("deterministic", True, f"two readable runs of {first.t.size} samples are identical")

    def pickles(self) -> None:
        assert self.built is not None
        controller = self.built.controller
        for label, value in (("the controller", controller), ("the scenario", self.scenario)):
            try:
                copy = pickle.loads(pickle.dumps(value))
            except Exception as error:
                self.record("pickles", False, f"pickling {label} failed: {_failure(error, self.law)}")
                return
            if type(copy) is not type(value):
                self.record("pickles", False, f"{label} unpickles as a {type(copy).__name__}")
                return
            if label == "the scenario" and copy != value:
                self.record("pickles", False, "the scenario unpickles as another scenario")
                return
        self.record("pickles", True, f"the {type(controller).__name__} and the scenario round-trip")

    def search_space(self) -> None:
        from edrm.control._search_space import SearchSpace, TunedGain

        try:
            space = self.kind.search_space(self.scenario)
        except Exception as error:
            self.record("search space", False, f"search_space failed: {_failure(error, self.law)}")
            return
        if not isinstance(space, SearchSpace):
            self.record(
                "search space", False, f"search_space returned a {type(space).__name__}; a SearchSpace is required"
            )
            return
        gains = tuple(space.gains)
        if not gains:
            self.record("search space", True, "empty: edrm tune has nothing to change")
            return
        for gain in gains:
            if not isinstance(gain, TunedGain):
                self.record("search space", False, f"a gain is a {type(gain).__name__}; a TunedGain is required")
                return
            if not gain.lower < gain.upper:  # TunedGain refuses it; a gain changed after construction is caught here
                self.record("search space", False, f"{gain.name}: lower {gain.lower!r} >= upper {gain.upper!r}")
                return
        try:
            current = space.current(self.scenario)
        except Exception as error:
            self.record("search space", False, f"space.current(scenario) failed: {_failure(error, self.law)}")
            return
        try:
            middle = {gain.name: gain.from_unit(0.5) for gain in gains}
            self.scenario.with_(space.changes(middle)).build()
        except Exception as error:
            self.record(
                "search space", False, f"the scenario with the middle of every range: {_failure(error, self.law)}"
            )
            return
        ranges = ", ".join(
            f"{gain.name} {gain.lower:g}…{gain.upper:g} ({_short(current.get(gain.name))})" for gain in gains
        )
        self.record(
            "search space", True, f"{len(gains)} gain{'s' if len(gains) > 1 else ''}: {ranges}; the keys resolve"
        )

    # the compiled loop

    def compiled(self) -> None:
        name = "compiled = readable"
        if self.law is not None and not self.law_functions_compile():
            return
        if self.any_failed():
            what = "the law's functions compile; " if self.law is not None else ""
            self.record(
                name, True,
                f"skipped: {what}the compiled run is compared only once every other check passes (a law's loop "
                "compiles for about a minute the first time)",
            )  # fmt: skip
            return
        from edrm.simulation import simulate_closed_loop

        assert self.built is not None
        try:
            compiled = simulate_closed_loop(**_arguments(self.built), name=self.name, engine="compiled")
        except ConfigError as error:
            text = str(error)
            if text.startswith("engine: 'compiled' is not available here"):
                self.record(name, True, f"skipped: no compiled path on {self.base.name}: {text.split(': ', 2)[-1]}")
            else:
                self.record(name, False, f"the compiled run failed: {text}")
            return
        except Exception as error:
            if _is_numba_error(error):
                self.record(name, False, f"numba cannot compile the loop: {compile_error_summary(error, self.law)}")
            else:
                self.record(name, False, f"the compiled run failed: {_failure(error, self.law)}")
            return
        readable = self.runs[0] if self.runs else self.readable_run()
        self.record(name, *_agreement(compiled, readable))

    def law_functions_compile(self) -> bool:
        """Whether ``voltages`` and ``update`` compile alone (numba), called on copies of the first sample's data."""
        from numba import njit

        from edrm.control._law import nominal_view, reference_view

        assert self.built is not None
        built = self.built
        controller: Any = built.controller
        n = built.plant.n_joints
        law = self.law
        try:
            view = nominal_view(
                controller.model, 0.0, built.initial_state[:n].copy(), built.initial_state[n : 2 * n].copy()
            )
            target = reference_view(_first_reference(built))
            state = np.array(controller.initial_state(), dtype=float)
            gains = _copied(controller.gains)
        except Exception as error:
            self.record("compiled = readable", False, _failure(error, law))
            return False
        out = np.zeros(n)
        calls: tuple[tuple[str, Callable[[], Any]], ...] = (
            ("voltages", lambda: njit(error_model="numpy")(_plain(law.voltages))(gains, 0.0, view, target, state, out)),
            ("update", lambda: njit(error_model="numpy")(_plain(law.update))(
                gains, 0.0, float(built.options.period), view, target, state, out.copy(), out.copy(), False,
                np.zeros(state.size),
            )),
        )  # fmt: skip
        for function, call in calls:
            try:
                call()
            except Exception as error:
                if not _is_numba_error(error):  # it compiled, and raised when called: the readable checks say why
                    continue
                where = f"{law.__qualname__}.{function}"
                self.record(
                    "compiled = readable", False, f"numba cannot compile {where}: {compile_error_summary(error, law)}"
                )
                return False
        return True


# -- helpers ------------------------------------------------------------------------------------------------------


def _arm(scenario: Scenario) -> Any:
    from edrm.config._build import build_arm

    return build_arm(scenario)


def _arguments(built: BuiltScenario) -> dict[str, Any]:
    return dict(
        plant=built.plant, controller=built.controller, path=built.path, reference_model=built.reference_model,
        initial_state=built.initial_state, options=built.options,
    )  # fmt: skip


def _first_reference(built: BuiltScenario) -> ReferenceSample:
    """The reference at t = 0 as the simulators make it: ``hd(0) = h(0)``, ``hd'(0) = 0``, ``hd''`` from eq. (16)."""
    from edrm.control._base import ReferenceSample

    plant = built.plant
    n, m = plant.n_joints, plant.arm.n_task
    h0 = np.asarray(plant.arm.forward_kinematics(built.initial_state[:n]), dtype=float)
    state = np.concatenate((h0, np.zeros(m)))
    path = np.asarray(built.path.positions(np.zeros(1))[0], dtype=float)
    acceleration = np.asarray(built.reference_model.acceleration(state, path), dtype=float)
    return ReferenceSample(path, state[:m].copy(), state[m:].copy(), acceleration)


def _copied(gains: Any) -> Any:
    if isinstance(gains, tuple):
        return tuple(_copied(value) for value in gains)
    return gains.copy() if isinstance(gains, np.ndarray) else gains


def _gains_problem(gains: Any) -> str | None:
    """Why ``gains`` is not a tuple of floats and float arrays (what numba compiles), or None."""
    if not isinstance(gains, tuple):
        return f"a {type(gains).__name__}; a tuple of floats and float arrays is required"
    for index, value in enumerate(gains):
        if isinstance(value, np.ndarray):
            if value.dtype != np.float64:
                return f"gains[{index}] with dtype {value.dtype}; float arrays (float64) are required"
        elif isinstance(value, tuple):
            problem = _gains_problem(value)
            if problem is not None:
                return f"in gains[{index}]: {problem}"
        elif isinstance(value, bool) or not isinstance(value, float | int | np.floating | np.integer):
            return f"gains[{index}] = {value!r} ({type(value).__name__}); floats and float arrays are required"
    return None


def _gains_text(gains: tuple) -> str:
    parts = []
    for value in gains:
        if isinstance(value, np.ndarray):
            parts.append(f"array{value.shape}")
        elif isinstance(value, tuple):
            parts.append(f"({_gains_text(value)})")
        else:
            parts.append(_short(value))
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def _state_problem(initial: Any, size: int, what: str) -> tuple[bool, str]:
    try:
        state = np.asarray(initial, dtype=float)
    except (TypeError, ValueError) as error:
        return False, f"{what} returned {initial!r}, not numbers: {error}"
    if state.shape != (size,):
        return False, f"{what} has shape {state.shape}; ({size},) is required (state_size = {size})"
    bad = _first_nonfinite(state)
    if bad is not None:
        return False, f"{what}[{bad}] = {float(state[bad])!r}; the initial state must be finite"
    return True, f"{size} state{'s' if size != 1 else ''}" + (f", initially {_vector_text(state)}" if size else "")


def _first_nonfinite(values: np.ndarray) -> int | None:
    bad = np.flatnonzero(~np.isfinite(values))
    return int(bad[0]) if bad.size else None


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float | int | np.floating) else repr(value)


def _vector_text(values: np.ndarray) -> str:
    shown = ", ".join(f"{float(v):.4g}" for v in values[:6])
    return f"[{shown}{', …' if values.size > 6 else ''}]"


def _changes(before: dict[str, np.ndarray], after: dict[str, np.ndarray]) -> str:
    """The arrays that differ, each with its first changed entry: ``"state (state[0]: 0 -> 1)"``; "" for none."""
    changed = []
    for key, old in before.items():
        new = after[key]
        if old.shape != new.shape or not np.array_equal(old, new, equal_nan=True):
            if old.shape != new.shape:
                changed.append(f"{key} (shape {old.shape} -> {new.shape})")
                continue
            index = tuple(int(i) for i in np.argwhere(~((old == new) | (np.isnan(old) & np.isnan(new))))[0])
            label = ", ".join(map(str, index))
            changed.append(f"{key} ({key.split('.')[-1]}[{label}]: {old[index]:.6g} -> {new[index]:.6g})")
    return ", ".join(changed)


def _first_difference(t: np.ndarray, a: np.ndarray, b: np.ndarray, threshold: float = 0.0) -> str:
    """`` from sample k (t = ... s): largest difference ...``: the first sample where ``|a - b| > threshold``."""
    if a.shape != b.shape:
        return f" (shapes {a.shape} and {b.shape})"
    with np.errstate(invalid="ignore"):
        difference = np.abs(a - b)
        differs = ~(difference <= threshold) & ~(np.isnan(a) & np.isnan(b))
    rows = np.flatnonzero(np.any(differs.reshape(len(a), -1), axis=1))
    if not rows.size:
        return ""
    k = int(rows[0])
    largest = float(np.max(np.where(differs, np.nan_to_num(difference, nan=np.inf), 0.0)))
    return f" from sample {k} (t = {float(t[k]):.6g} s): largest difference {largest:.3g}"


def _agreement(compiled: SimulationResult, readable: SimulationResult) -> tuple[bool, str]:
    """Whether the compiled run follows the readable one to :data:`TOLERANCE` (relative) in u and q, and how closely."""
    if compiled.t.size != readable.t.size:
        return False, f"the compiled run has {compiled.t.size} samples, the readable one {readable.t.size}"
    measured = []
    for label, unit, a, b in (("u", "V", compiled.u, readable.u), ("q", "rad", compiled.q, readable.q)):
        scale = max(float(np.max(np.abs(b))), 1e-300 if label == "u" else 1.0)
        error = float(np.max(np.abs(a - b))) if a.size else 0.0
        if not error <= TOLERANCE * scale:
            where = _first_difference(readable.t, a, b, TOLERANCE * scale)
            return False, (
                f"{label} differs by {error:.3g} {unit} (tolerance {TOLERANCE:g} x {scale:.3g}){where}: the compiled "
                "loop and the readable simulator run the same law differently (a Python-only construct, integer "
                "arithmetic, state kept outside the state vector, or a discontinuity such as sign(s) at s = 0 "
                "amplifying round-off?)"
            )
        measured.append(f"{label} to {error / scale:.2g}")
    a, b = compiled.controller_state, readable.controller_state
    if a.shape != b.shape:
        return False, f"the controller states have shapes {a.shape} (compiled) and {b.shape} (readable)"
    if a.size:
        peaks = np.maximum(np.max(np.abs(b), axis=0), 1e-300)  # each state relative to its own peak
        errors = np.max(np.abs(a - b), axis=0)
        worst = int(np.argmax(errors / peaks))
        allowed = TOLERANCE * peaks[worst]
        if not errors[worst] <= allowed:
            where = _first_difference(readable.t, a[:, worst], b[:, worst], allowed)
            return False, (
                f"the controller state [{worst}] differs by {errors[worst]:.3g} (tolerance {TOLERANCE:g} x its peak "
                f"{peaks[worst]:.3g}){where}"
            )
        measured.append(f"the states to {float(np.max(errors / peaks)):.2g}")
    return True, f"{readable.t.size} samples agree, relative to their peaks: {', '.join(measured)}"


# -- exceptions, summarised ---------------------------------------------------------------------------------------


def _module_file(law: type) -> str:
    import sys

    module = sys.modules.get(law.__module__)
    path = getattr(module, "__file__", None)
    if not path:
        return f"module {law.__module__}"
    try:
        shown = os.path.relpath(path)
    except ValueError:  # another drive (Windows)
        shown = path
    return shown if not shown.startswith("..") else path


def _failure(error: BaseException, law: Any = None) -> str:
    """``Type: first line of the message``, with the line of the law's file it was raised from where it was."""
    lines = [line for line in ANSI_ESCAPES.sub("", str(error)).splitlines() if line.strip()]
    if isinstance(error, ConfigError) and lines:  # edrm's own message names the key and what is allowed
        return " ".join(line.strip() for line in lines)
    text = f"{type(error).__name__}: {lines[0].strip()}" if lines else type(error).__name__
    file = law_file(law)
    if file is not None:
        trace = error.__traceback__
        found = None
        while trace is not None:
            if os.path.realpath(trace.tb_frame.f_code.co_filename) == file:
                found = trace
            trace = trace.tb_next
        if found is not None:
            text += f" (at {os.path.basename(file)}, line {found.tb_lineno}, in {found.tb_frame.f_code.co_name})"
    return text


def _is_numba_error(error: BaseException) -> bool:
    return type(error).__module__.startswith("numba")


__all__ = ["CHECK_NAMES", "ControllerCheck", "check_controller", "check_status"]

"""The compiled closed loops for a user's :class:`~edrm.control.ControlLaw`, made once per law and process.

The loop for URDF arms is :func:`edrm.simulation._chain_loop_kernels.make_chain_core`, the two-link arm's
:func:`edrm.simulation._kernels.make_two_link_law_core`, each with the law's ``voltages`` and ``update``
compiled into it (numba; without reference counting unless the law allocates: :func:`needs_refcounting`), cached
on disk under the law's identity (its ``module:qualname`` and a hash of its module's source, ``law_identity``):
the first run of a new or edited law compiles the loop (minutes), every later process loads it (seconds).
"""

from __future__ import annotations

import os
import re
from typing import Any

from numba import njit

from edrm.control._law import ControlLaw, law_identity

_CORES: dict[str, Any] = {}


def _wrapped(law: type[ControlLaw]) -> tuple[Any, Any, Any]:
    """The law's functions in the loop's form: ``law_state`` is ``(state, next_state)``.

    The law's own functions are inlined into the loop: a call between separately compiled functions would count
    the references of every array it passes (the view's thirteen among them), about a microsecond per sample.
    """
    voltages = njit(inline="always", error_model="numpy")(getattr(law.voltages, "py_func", law.voltages))
    update = njit(inline="always", error_model="numpy")(getattr(law.update, "py_func", law.update))

    @njit(inline="always", error_model="numpy")
    def law_voltages(gains, t, view, reference, law_state, out):  # type: ignore[no-untyped-def]
        voltages(gains, t, view, reference, law_state[0], out)

    @njit(inline="always", error_model="numpy")
    def law_update(gains, t, period, view, reference, law_state, asked, applied, limited):  # type: ignore[no-untyped-def]
        update(gains, t, period, view, reference, law_state[0], asked, applied, limited, law_state[1])
        for i in range(law_state[0].size):
            law_state[0][i] = law_state[1][i]

    @njit(inline="always", error_model="numpy")
    def law_state_row(gains, law_state, row):  # type: ignore[no-untyped-def]
        for i in range(law_state[0].size):
            row[i] = law_state[0][i]

    return law_voltages, law_update, law_state_row


def law_core(law: type[ControlLaw], *, refcounting: bool = False) -> Any:
    """The compiled loop's ``run_chain`` for ``law`` (made on first use in this process).

    ``refcounting``: the loop with numba's reference counting, for a law that allocates (:func:`needs_refcounting`).
    """
    identity = law_identity(law)
    key = f"{identity}|refcounting" if refcounting else identity
    core = _CORES.get(key)
    if core is None:
        from edrm.simulation._chain_loop_kernels import make_chain_core

        core = make_chain_core(*_wrapped(law), identity=key, nrt=refcounting)
        _CORES[key] = core
    return core


def two_link_law_core(law: type[ControlLaw], *, refcounting: bool = False) -> Any:
    """The two-link arm's kernels with ``law`` in it, ``(general, plain)`` (``_kernels.make_two_link_law_core``)."""
    identity = law_identity(law)
    key = f"two-link|{identity}|{refcounting}"
    core = _CORES.get(key)
    if core is None:
        from edrm.simulation._kernels import make_two_link_law_core

        core = make_two_link_law_core(*_wrapped(law), identity=identity, refcounting=refcounting)
        _CORES[key] = core
    return core


_REFCOUNTING: dict[tuple[str, str], bool] = {}


def needs_refcounting(controller: Any) -> bool:
    """Whether the law of ``controller`` (a ``LawController``) needs numba's reference counting: it allocates.

    Its ``voltages`` and ``update`` are compiled on their own without reference counting for the arguments the
    loop hands them (a second or so, once per process and law); a law that allocates an array (``np.zeros``,
    ``a @ b``, ...) fails to type that way and then runs in a loop with reference counting, several times slower per
    sample. A law that numba cannot compile at all is reported when its loop compiles, not here.
    """
    import numba
    import numpy as np
    from numba.core.errors import NumbaError

    from edrm.control._law import NominalView, ReferenceView

    m, n, size = controller.model.arm.n_task, controller.model.n_joints, controller.n_states
    gains = controller.gains
    key = (law_identity(controller.law), str(numba.typeof(gains)))
    known = _REFCOUNTING.get(key)
    if known is not None:
        return known
    vector, matrix = np.zeros(n), np.zeros((m, n))
    view = NominalView(vector, vector, np.zeros(m), np.zeros(m), matrix, np.zeros(m), np.zeros((n, n)), vector,
                       vector, vector, vector, matrix, np.zeros(m))  # fmt: skip
    reference = ReferenceView(np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m))
    state = np.zeros(size)
    calls = (
        (controller.law.voltages, (gains, 0.0, view, reference, state, vector)),
        (controller.law.update, (gains, 0.0, 1e-3, view, reference, state, vector, vector, False, state)),
    )
    answer = False
    for function, arguments in calls:
        probe = njit(error_model="numpy", _nrt=False)(getattr(function, "py_func", function))  # type: ignore[call-overload]  # numba-stubs lack _nrt
        try:
            probe.compile(tuple(numba.typeof(argument) for argument in arguments))
        except NumbaError:
            answer = True
            break
    _REFCOUNTING[key] = answer
    return answer


def first_sample_error(controller: Any, plant: Any, path: Any, reference_model: Any, x0: Any) -> str | None:
    """What is wrong with a law's voltages on the first sample (shape, NaN), read on the readable path; or None.

    The law runs once at t = 0 on the initial state (the reference model starting at the plant's ``h(q0)``), as
    the first sample of a run would call it.
    """
    import numpy as np

    from edrm.control._base import ReferenceSample

    n = plant.n_joints
    h0 = plant.arm.forward_kinematics(x0[:n])
    state = np.concatenate((h0, np.zeros(h0.size)))
    vd = path.position(0.0)
    reference = ReferenceSample(vd, h0, np.zeros(h0.size), reference_model.acceleration(state, vd))
    try:
        evaluation = controller.evaluate(0.0, x0[:n].copy(), x0[n : 2 * n].copy(), reference,
                                         controller.initial_state())  # fmt: skip
    except Exception as error:  # the user's law: any error it raises is reported with its type
        return f"its voltages(...) raised {type(error).__name__}: {error}"
    return voltages_problem(evaluation.voltages, plant.arm.joint_names)


def voltages_problem(voltages: Any, joint_names: tuple[str, ...]) -> str | None:
    """What is wrong with a law's voltages at t = 0 (not one per joint, or not finite), or None when nothing is.

    The one test of a first sample: a run's or study's preflight and ``edrm check-controller`` both use it.
    """
    import numpy as np

    voltages = np.asarray(voltages)
    n = len(joint_names)
    if voltages.shape != (n,):
        return (
            f"the voltages have shape {voltages.shape}; ({n},), one per joint ({', '.join(joint_names)}), is required"
        )
    bad = np.flatnonzero(~np.isfinite(voltages))
    if bad.size:
        j = int(bad[0])
        shown = np.array2string(voltages, precision=4, separator=", ")
        return (
            f"u[{j}] ({joint_names[j]}) = {float(voltages[j])!r} at t = 0; the voltages must be finite (u = {shown} V)"
        )
    return None


#: Terminal colour codes, which numba puts in its messages.
ANSI_ESCAPES = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
_LOCATION = re.compile(r'^File "(?P<file>[^"]+)", line (?P<line>\d+):')
_RAISED_FROM = re.compile(r"Raised from (?P<file>\S+) \((?P<line>\d+)\)")


def law_file(law: Any) -> str | None:
    """The real path of the file of ``law``'s module, or None."""
    import sys

    if law is None:
        return None
    module = sys.modules.get(law.__module__)
    path = getattr(module, "__file__", None)
    return os.path.realpath(path) if path else None


#: How numba's typing errors mark the call that failed (a doctest-like prompt; spelt so that no doctest is seen here).
_NUMBA_PROMPT = ">" * 3 + " "


def compile_error_summary(error: BaseException, law: Any) -> str:
    """What numba says, in a line: its type, the message's first line, the law's file, line and source line.

    Used where a law fails to compile: a run's or study's ConfigError and ``edrm check-controller``.
    """
    import linecache

    lines = [line.rstrip() for line in ANSI_ESCAPES.sub("", str(error)).splitlines()]
    meaningful = [
        line.strip() for line in lines
        if line.strip() and not line.startswith(("Failed in ", "During:")) and not line.strip().startswith("During:")
    ]  # fmt: skip
    reason = meaningful[0] if meaningful else type(error).__name__
    signature = next((line.strip() for line in lines if line.strip().startswith(_NUMBA_PROMPT)), None)
    if signature is not None:
        reason += f" {signature[4:]}"
    source_file = law_file(law)
    locations: list[tuple[str, int, str]] = []
    for index, line in enumerate(lines):
        match = _LOCATION.match(line.strip())
        if match is None:
            continue
        source = ""
        for following in lines[index + 1 :]:
            stripped = following.strip()
            if stripped == "^" or (stripped and set(stripped) == {"^"}):
                break
            if _LOCATION.match(stripped) or stripped.startswith("During:"):
                break
            if stripped and stripped != "<source elided>":
                source = stripped
        locations.append((match["file"], int(match["line"]), source))
    raised = _RAISED_FROM.search(" ".join(lines))
    if raised is not None:
        path, number = raised["file"], int(raised["line"])
        locations.insert(0, (path, number, linecache.getline(path, number).strip()))
    reason = re.sub(r"\s*Raised from \S+ \(\d+\)\.?", "", reason)
    text = f"{type(error).__name__}: {reason}"
    if locations:
        chosen = locations[0]
        if source_file is not None:
            base = os.path.basename(source_file)
            chosen = next((where for where in locations if os.path.basename(where[0]) == base), chosen)
        file, number, source = chosen
        text += f" (at {os.path.basename(file)}, line {number}" + (f": {source}" if source else "") + ")"
    return text

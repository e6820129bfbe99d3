"""The compiled closed loop for a user's :class:`~edrm.control.ControlLaw`, made once per law and process.

The loop is :func:`edrm.simulation._chain_loop_kernels.make_chain_core` with the law's ``voltages`` and
``update`` compiled into it (numba, with reference counting, so that a law may allocate), cached on disk under
the law's identity (its ``module:qualname`` and a hash of its module's source, ``law_identity``): the first run
of a new or edited law compiles the loop (minutes), every later process loads it (seconds).
"""

from __future__ import annotations

from typing import Any

from numba import njit

from edrm.control._law import ControlLaw, law_identity

_CORES: dict[str, Any] = {}


def _wrapped(law: type[ControlLaw]) -> tuple[Any, Any, Any]:
    """The law's functions in the loop's form: ``law_state`` is ``(state, next_state)``."""
    voltages = njit(error_model="numpy")(getattr(law.voltages, "py_func", law.voltages))
    update = njit(error_model="numpy")(getattr(law.update, "py_func", law.update))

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


def law_core(law: type[ControlLaw]) -> Any:
    """The compiled loop's ``run_chain`` for ``law`` (made on first use in this process)."""
    identity = law_identity(law)
    core = _CORES.get(identity)
    if core is None:
        from edrm.simulation._chain_loop_kernels import make_chain_core

        core = make_chain_core(*_wrapped(law), identity=identity, nrt=True)
        _CORES[identity] = core
    return core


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
    voltages = np.asarray(evaluation.voltages)
    if voltages.shape != (n,):
        return f"its voltages have shape {voltages.shape} on the first sample; ({n},) is required"
    if not np.all(np.isfinite(voltages)):
        return f"its voltages on the first sample (t = 0) are {voltages.tolist()!r}; finite numbers are required"
    return None


def compile_error_summary(error: BaseException, law: type[ControlLaw]) -> str:
    """The numba error of a law in a few lines: its kind, what it says first, and the law's lines it names."""
    import inspect

    text = str(error)
    try:
        law_file = inspect.getsourcefile(law) or ""
    except TypeError:
        law_file = ""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    first = next((line for line in lines if not line.startswith("During:")), type(error).__name__)
    places = [line for line in lines if law_file and law_file in line][:2]
    return "; ".join([f"{type(error).__name__}: {first}", *places])

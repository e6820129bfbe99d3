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

"""One notice before numba compiles a core that its on-disk cache does not hold (the first use after install).

The simulation and study layers call :func:`announce_compilation` with the core (a numba dispatcher) they are about
to call; the command line registers a listener (:func:`set_compile_listener`) that prints the notice its own way.
Without a listener the notice goes to stderr, so a script or notebook is told too. Each core is announced once per
process.

Whether a core is cached is read from numba's on-disk index of the dispatcher, not from timing: numba keeps one
index per function, with an entry per compiled signature keyed by the signature, this machine's CPU and numba's
build (``codegen.magic_tuple()``) and hashes of the function's bytecode; it ignores an index whose source stamp
(the file's modification time and size) no longer matches. A core counts as cached when its index is fresh and
holds an entry for this machine and the current bytecode. Every call site passes a core the same argument types
(C-contiguous float64 arrays, int64 and float64 scalars), so that entry is the one numba loads.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

#: What each core is, and how long its first compilation takes on the project's 2-core machine, in CPU time (numba
#: compiles on one core; the machine is shared, so wall times under load are longer). Measured with an empty
#: ``NUMBA_CACHE_DIR`` on 2026-12-21: a first ``edrm run paper`` took 117 s of CPU time; a first ``edrm run
#: ur5-position`` had not finished compiling the URDF core after 120 s of CPU time; the first ``edrm compare``
#: of issue 26 compiled for about five minutes (the two-link core for the other controllers, on a loaded machine).
#: On 2026-12-24 (quiet machine, two compiling at once): that core 105 s of CPU time (110 s wall), the URDF core
#: a little longer, a two-link core with a ControlLaw in it 130 to 170 s of wall time per variant.
CORES: dict[str, tuple[str, str]] = {
    "run_batch_plain": ("the simulation core for the paper's setup", "about 2 min"),
    "run_batch": ("the simulation core for the other controllers, loads and sensor models", "about 2 to 5 min"),
    "run_chain": ("the URDF core (one for every robot)", "more than 2 min"),
    # the two-link core with a ControlLaw in it (announced with its kind)
    "run_law_batch": ("the two-link core (friction, loads, sensors)", "about 3 min"),
    "run_law_batch_plain": ("the two-link core", "about 3 min"),
}

_listener: Callable[[str], None] | None = None
_announced: set[str] = set()


def set_compile_listener(listener: Callable[[str], None] | None) -> None:
    """Send the compile notices to ``listener`` (one line of text each) instead of stderr; None: back to stderr."""
    global _listener
    _listener = listener


def is_cached(dispatcher: Any) -> bool:
    """Whether numba holds ``dispatcher``'s machine code: compiled in this process, or in a fresh on-disk cache.

    Reads numba's cache index (private attributes of numba 0.6x: ``_cache._cache_file._load_index`` and
    ``_cache._index_key``); a numba without them counts as cached, so an unknown numba gets no false notice.
    """
    if dispatcher.overloads:
        return True
    cache: Any = getattr(dispatcher, "_cache", None)
    try:
        index = cache._cache_file._load_index()  # {} when missing, of another numba or stale
        _, machine, code = cache._index_key((), dispatcher.targetctx.codegen())
    except (AttributeError, TypeError, ValueError, OSError, EOFError):
        return True
    return any(key[1:] == (machine, code) for key in index)


def announce_compilation(dispatcher: Any, *, law: str | None = None) -> None:
    """Tell the listener (or stderr) before ``dispatcher``, a core of :data:`CORES`, is compiled; once per process.

    ``law``: the core is a loop made around this ControlLaw kind (``edrm.simulation._law_core``): the URDF loop
    (``run_chain``) or the two-link core (``run_law_batch``, ``run_law_batch_plain``).
    """
    name = getattr(getattr(dispatcher, "py_func", None), "__name__", "")
    key = name if law is None else f"{name}:{law}"
    if key in _announced or name not in CORES:
        return
    _announced.add(key)
    if is_cached(dispatcher):
        return
    what, how_long = CORES[name]
    if law is not None and name == "run_chain":
        what, how_long = f"the URDF loop with controller {law!r}", "about 1 min"
    elif law is not None:
        what = f"{what} with controller {law!r}"
    notice = f"compiling {what} with numba (first run only, {how_long} on 2 cores; cached afterwards)"
    if _listener is not None:
        _listener(notice)
    else:
        print(f"edrm: {notice}", file=sys.stderr)

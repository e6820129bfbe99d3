"""numba's on-disk cache for a compiled loop made around a controller law (a closure over the law's functions).

numba keys a closure's cache entry on its free variables, pickled; a numba dispatcher pickles with an identity
drawn afresh in each process, so a loop made around a law would be compiled again in every process (and its cache
would grow by one entry each time). :func:`cache_under` keys the entry on a stable name instead: the law's
``module:qualname`` and a hash of its module's source (``edrm.control._law.law_identity``), so that an edited law
is compiled again and an unchanged one is loaded. numba still checks the loop's own source file (edrm's kernel
module) as it does for every cached function. This reads a private method of numba 0.6x's cache
(``_index_key``); ``pyproject.toml`` pins numba to that series.
"""

from __future__ import annotations

import hashlib
from typing import Any

from numba.core.caching import FunctionCache


class _IdentityCache(FunctionCache):
    """numba's function cache with the closure's variables replaced by ``identity`` in its index key."""

    def __init__(self, py_func: Any, identity: str) -> None:
        self._identity = identity
        super().__init__(py_func)

    def _index_key(self, sig: Any, codegen: Any) -> tuple:
        key = super()._index_key(sig, codegen)
        return (*key[:2], (key[2][0], hashlib.sha256(self._identity.encode()).hexdigest()))


#: The modules whose code a compiled loop holds (the kernels and the built-in controllers' laws): a change to any of
#: them makes every loop compile again (numba itself checks only the file of the function it caches, not the files
#: of the functions it calls).
KERNEL_MODULES = (
    "edrm.control._adrc",
    "edrm.control._anti_windup",
    "edrm.control._fourier_adaptive",
    "edrm.control._law",
    "edrm.control._proposed",
    "edrm.control._sliding_mode",
    "edrm.control._time_delay",
    "edrm.simulation._chain_control_kernels",
    "edrm.simulation._chain_kernels",
    "edrm.simulation._chain_loop_kernels",
    "edrm.simulation._chain_plant_kernels",
    "edrm.simulation._chain_unrolled_ldl",
    "edrm.simulation._kernels",
    "edrm.simulation._law_core",
)


def kernel_sources_digest() -> str:
    """A hash of the source files of :data:`KERNEL_MODULES` (read once per process)."""
    global _DIGEST
    if _DIGEST is None:
        import importlib.util

        hasher = hashlib.sha256()
        for name in KERNEL_MODULES:
            spec = importlib.util.find_spec(name)
            origin = None if spec is None else spec.origin
            hasher.update(name.encode())
            if origin is not None:
                with open(origin, "rb") as source:
                    hasher.update(source.read())
        _DIGEST = hasher.hexdigest()[:16]
    return _DIGEST


_DIGEST: str | None = None


def cache_under(dispatcher: Any, identity: str) -> None:
    """Cache ``dispatcher`` (a numba dispatcher made in a function, not yet compiled) on disk under ``identity``.

    The key also holds :func:`kernel_sources_digest`, so that a changed kernel module is never served stale code.
    """
    dispatcher._cache = _IdentityCache(dispatcher.py_func, f"{identity}|kernels:{kernel_sources_digest()}")

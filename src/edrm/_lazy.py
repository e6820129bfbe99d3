"""Lazy public re-exports for edrm's packages (PEP 562 module ``__getattr__`` and ``__dir__``).

Each ``__init__.py`` names its public objects and the private module that defines each one; the
module is imported on first access to one of its names. So ``import edrm`` or ``edrm --help``
costs what it uses: python-control, scipy.signal, numba and matplotlib are loaded only by the
code that needs them, not by a package being imported.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any


def attach(
    package: str, exports: Mapping[str, Iterable[str]], *, submodules: Iterable[str] = ()
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """Module ``__getattr__``, ``__dir__`` and ``__all__`` for a package with lazy re-exports.

    Parameters
    ----------
    package : str
        The package's ``__name__``, e.g. ``"edrm.control"``.
    exports : mapping of str to iterable of str
        Private module (relative to ``package``, e.g. ``"_proposed"``) to the public names it defines.
    submodules : iterable of str, optional
        Public submodules that are part of ``__all__`` (e.g. ``"scenarios"`` in ``edrm``).

    Returns
    -------
    __getattr__ : callable
        Imports the defining module on first access and caches the object in the package, so later
        accesses are plain attribute lookups. A name that is no export but a submodule of the
        package (``edrm.control`` after ``import edrm``) imports that submodule, as the eager
        imports did before; anything else raises ``AttributeError``.
    __dir__ : callable
        The package's globals plus ``__all__``.
    __all__ : list of str
        Every export and public submodule, sorted.
    """
    origin: dict[str, str] = {}
    for module, names in exports.items():
        for name in names:
            if name in origin:
                raise ValueError(f"{package}: {name!r} is exported by both {origin[name]} and {module}")
            origin[name] = module
    public_submodules = tuple(submodules)
    names_all = sorted([*origin, *public_submodules])

    def __getattr__(name: str) -> Any:
        namespace = sys.modules[package].__dict__
        if name in origin:
            value = getattr(importlib.import_module(f"{package}.{origin[name]}"), name)
            namespace[name] = value
            return value
        if _is_submodule(package, name):
            return importlib.import_module(f"{package}.{name}")  # which binds it in the package
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(sys.modules[package].__dict__) | set(names_all))

    return __getattr__, __dir__, names_all


def _is_submodule(package: str, name: str) -> bool:
    # Dunders are probes (copy, inspect, doctest) and never submodules; a dotted name is no attribute.
    if not name.isidentifier() or name.startswith("__"):
        return False
    return importlib.util.find_spec(f"{package}.{name}") is not None

"""Package exports imported on first use (PEP 562).

A workflow job imports only the stage module its command needs; a package ``__init__`` that
imported every module eagerly would make each job pay for all of them (for ``egbm analyse run``
and the movies, the study tables' scipy.stats; for ``egbm build calibrated``, the packing,
fabric and DFN modules).
"""

from __future__ import annotations

import importlib


def lazy_exports(package: str, exports: dict[str, tuple[str, ...]], namespace: dict):
    """``(__getattr__, __dir__)`` for ``package`` whose public names live in the modules of
    ``exports`` (module name -> names); each name is imported on first use and then kept in
    ``namespace`` (the package's ``globals()``)."""
    owner = {name: module for module, names in exports.items() for name in names}

    def __getattr__(name):
        module = owner.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(owner))

    return __getattr__, __dir__

"""The contact laws, one module each, and their registry.

:data:`REGISTRY` lists the laws in kernel order: the engine groups the contacts by law in
this order (contiguous ranges), the kernels run one loop per law, and the model file accepts
the ``contact_model`` codes and keys of the registered laws. A new law is one module that
builds a :class:`~egbm.dem.laws.base.ContactLaw` and one line below (or, for a law defined
elsewhere, a call to :func:`register` before the model is loaded).
"""

from __future__ import annotations

from egbm.dem.laws import linear, pbond, sjoint
from egbm.dem.laws.base import (
    BONDED,
    BROKEN_SHEAR,
    BROKEN_TENSION,
    NEVER_BONDED,
    ContactLaw,
    Field,
    StaticRows,
    linear_update,
)

#: the registered laws, in kernel order (parallel bonds first: most contacts, most work; the
#: linear law last, since the neighbour search's contacts join its group at the end)
REGISTRY: list[ContactLaw] = [pbond.LAW, sjoint.LAW, linear.LAW]


def register(law: ContactLaw) -> ContactLaw:
    """Add ``law`` to the registry, before the linear law (which stays last: the neighbour
    search's contacts are appended to its group). Its code, name and model keys must be new;
    registering the same law object again is a no-op. Returns the law."""
    for known in REGISTRY:
        if known is law:
            return law
        if known.code == law.code or known.name == law.name:
            raise ValueError(f"contact law {law.name!r} (code {law.code}) clashes with the "
                             f"registered {known.name!r} (code {known.code})")
    for key in law.fields:
        owner = next((k.name for k in REGISTRY if key in k.fields), None)
        if owner is not None:
            raise ValueError(f"contact law {law.name!r}: model key {key!r} belongs to {owner!r}")
    REGISTRY.insert(len(REGISTRY) - 1, law)
    return law


def unregister(law: ContactLaw) -> None:
    """Remove a law added by :func:`register` (tests); the built-in laws stay."""
    if law in (pbond.LAW, sjoint.LAW, linear.LAW):
        raise ValueError(f"the built-in law {law.name!r} can not be removed")
    REGISTRY[:] = [k for k in REGISTRY if k is not law]


def law_of_code(code: int) -> ContactLaw:
    """The registered law of a model-file ``contact_model`` code (KeyError if none)."""
    for law in REGISTRY:
        if law.code == code:
            return law
    raise KeyError(code)


def law_named(name: str) -> ContactLaw:
    """The registered law called ``name`` (KeyError if none)."""
    for law in REGISTRY:
        if law.name == name:
            return law
    raise KeyError(name)


def codes() -> dict[int, str]:
    """``contact_model`` code -> law name of every registered law."""
    return {law.code: law.name for law in REGISTRY}


def table_widths() -> tuple[int, int]:
    """(kp, kh) row widths that hold every registered law's columns."""
    return max(law.n_kp for law in REGISTRY), max(law.n_kh for law in REGISTRY)


# the scalar updates, for tests and diagnostics
single_linear = linear.single_linear
single_pbond = pbond.single_pbond
single_sjoint = sjoint.single_sjoint
pbond_update = pbond.update
sjoint_update = sjoint.update
linear_stiffness = linear.stiffness
pbond_stiffness = pbond.stiffness
sjoint_stiffness = sjoint.stiffness
pbond_break_factor = pbond.break_factor_of
sjoint_break_factor = sjoint.break_factor_of

__all__ = [
    "BONDED", "BROKEN_SHEAR", "BROKEN_TENSION", "NEVER_BONDED", "REGISTRY", "ContactLaw",
    "Field", "StaticRows", "codes", "law_named", "law_of_code", "linear_update", "register",
    "table_widths", "unregister",
]

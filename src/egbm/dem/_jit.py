"""The one place where numba compiler options for the DEM kernels are chosen.

``contract`` lets LLVM fuse multiply-adds and ``nsz`` ignores the sign of zero; neither
reorders sums, so a run gives the same bits whatever the thread count (the kernels never
reduce in parallel). ``nnan``/``ninf`` are deliberately absent: the safety checks test for
non-finite values.
"""

from __future__ import annotations

from numba import njit

FASTMATH = frozenset({"contract", "nsz"})


def kernel(func=None, *, parallel: bool = False, cache: bool = True):
    """``numba.njit`` with the project's cache, fastmath and ``error_model='numpy'`` settings."""
    def wrap(f):
        return njit(cache=cache, fastmath=set(FASTMATH), parallel=parallel,
                    error_model="numpy")(f)
    return wrap if func is None else wrap(func)


def inline(func):
    """A small scalar helper inlined into the kernels that call it."""
    return njit(cache=True, fastmath=set(FASTMATH), error_model="numpy", inline="always")(func)

"""Warnings about input that may be legitimate but looks wrong.

A warning is printed as one line on stderr, ``egbm <command>: warning: <message>``, and
collected into the step's summary (a ``warnings`` list in summary.json or stats.json) so that
the workflow report can list it. ``egbm.cli`` sets the command name.
"""

from __future__ import annotations

import sys

_command = "egbm"


class UserError(Exception):
    """An error caused by the user's input or settings; ``egbm`` prints it as one line.

    (Defined here rather than in :mod:`egbm.cli`, so that ``python -m egbm.cli``, whose
    ``__main__`` is a second copy of that module, catches the same class.)
    """


def set_command(name: str | None) -> None:
    """Name the running ``egbm`` subcommand for the warning prefix."""
    global _command
    _command = f"egbm {name}" if name else "egbm"


def one_line(message) -> str:
    """``message`` as one line: its non-blank lines, stripped, joined by ``"; "``."""
    return "; ".join(line.strip() for line in str(message).splitlines() if line.strip())


def warn(message: str, collected: list[str] | None = None) -> str:
    """Print ``message`` as one warning line on stderr and append it to ``collected``."""
    message = one_line(message)
    print(f"{_command}: warning: {message}", file=sys.stderr)
    if collected is not None:
        collected.append(message)
    return message


#: pixel sides [m] outside which a photo or raster is probably given in the wrong unit:
#: 1e-4 mm (a high-magnification micrograph) to 1 mm (a coarse scan of a slab)
PLAUSIBLE_PIXEL_SIZE_M = (1e-7, 1e-3)


def check_pixel_size_plausible(pixel_size_m: float, *, what: str, option: str = "--pixel-size-mm",
                               collected: list[str] | None = None) -> None:
    """Warn when a pixel side [m] lies outside :data:`PLAUSIBLE_PIXEL_SIZE_M`."""
    low, high = PLAUSIBLE_PIXEL_SIZE_M
    if not low <= pixel_size_m <= high:
        warn(f"{what}: pixel size {pixel_size_m * 1e3:g} mm ({option}) is outside the plausible "
             f"range {low * 1e3:g} to {high * 1e3:g} mm per pixel; check its unit (mm)", collected)

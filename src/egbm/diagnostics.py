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


def warn(message: str, collected: list[str] | None = None) -> str:
    """Print ``message`` as one warning line on stderr and append it to ``collected``."""
    message = " ".join(str(message).split())  # one line, whatever the caller built
    print(f"{_command}: warning: {message}", file=sys.stderr)
    if collected is not None:
        collected.append(message)
    return message

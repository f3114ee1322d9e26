"""What the sub-commands share: the exit codes, the parser class, the argument types.

Also what more than one command uses: :func:`_command`, which adds a sub-command with its
line in the list, the reader of a ``--cameras`` file and the warning line.
"""

from __future__ import annotations

import argparse
import math
import re
import signal
import sys
from typing import NoReturn

from armvision.camera import Camera

EXIT_USAGE = 2
EXIT_INTERRUPT = 130
EXIT_TERMINATED = 128 + signal.SIGTERM
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE

#: A negative number as argparse should see it: a value, not an option, including the
#: scientific notation ``estimate`` prints (``-2e-05``); argparse's own pattern misses it.
#: ``-inf`` and ``-nan`` too, so that they get the option's own message (not finite).
_NEGATIVE_NUMBER = re.compile(r"^-((\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|inf|infinity|nan)$", re.I)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line with a pointer to --help."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _real_time_factor(text: str) -> float:
    value = _finite_float(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text!r}")
    return value


def _warn(message: str) -> None:
    print(f"armvision: warning: {message}", file=sys.stderr)


def _cameras(path: str | None) -> tuple[Camera, ...]:
    """The cameras of a ``--cameras`` file, or the nominal ones (SPEC section 2)."""
    from armvision.camera import CAMERAS
    from armvision.camera_file import read_cameras

    return CAMERAS if path is None else read_cameras(path)


def _command(
    sub: argparse._SubParsersAction, name: str, what: str, more: str = ""
) -> argparse.ArgumentParser:
    """A sub-command: ``what`` is its line in the list and its description's first line."""
    description = f"{what[0].upper()}{what[1:]}." + (f"\n\n{more}" if more else "")
    parser: argparse.ArgumentParser = sub.add_parser(
        name,
        help=what,
        description=description,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    return parser

"""The ``armvision`` command: argparse sub-commands that call the package.

Errors a user can fix (bad numbers, files, folders, a machine without OpenGL) end with one
line on stderr, ``armvision <command>: error: <what is wrong and how to fix it>``, and exit
code 2; an interrupt (Ctrl-C) exits with 130 and SIGTERM with 143, both with one line.
Nothing is left half-written.

The sub-commands live in one module per group: :mod:`~armvision.cli.geometry` (``fk``,
``render``, ``estimate``, ``calibrate``), :mod:`~armvision.cli.runs` (``run``,
``replay``, ``sweep``), :mod:`~armvision.cli.ros_nodes` (``ros``); what they share is in
:mod:`~armvision.cli.options`. This module builds the parser and runs a command.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence

from armvision import __version__
from armvision.cli import geometry, ros_nodes, runs
from armvision.cli.options import (
    EXIT_BROKEN_PIPE,
    EXIT_INTERRUPT,
    EXIT_TERMINATED,
    EXIT_USAGE,
    _Parser,
)
from armvision.cli.runs import NAMED_TASK_HELP, TASK_HELP
from armvision.io import InputError


def build_parser() -> argparse.ArgumentParser:
    """The ``armvision`` argument parser."""
    parser = _Parser(
        prog="armvision",
        description="The two-camera robot vision and control coursework, without ROS.",
    )
    parser.add_argument("--version", action="version", version=f"armvision {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    geometry.add_commands(sub)
    runs.add_commands(sub)
    ros_nodes.add_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``armvision`` command line; returns the exit code."""
    from armvision.sim._gl import RenderUnavailable

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["ros"]:
        from armvision.ros import strip_remappings

        argv = strip_remappings(argv)  # roslaunch's __name:= and users' remappings
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    # rospy handles SIGTERM its own way in the ROS nodes.
    with _sigterm_as_interrupt() if args.command != "ros" else contextlib.nullcontext():
        try:
            return func(args)
        except (InputError, RenderUnavailable) as error:
            print(f"armvision {args.command}: error: {error}", file=sys.stderr)
            return EXIT_USAGE
        except Terminated:
            print(f"armvision {args.command}: terminated; nothing was written", file=sys.stderr)
            return EXIT_TERMINATED
        except BrokenPipeError:
            # The reader went away (``armvision fk ... | head``): stop quietly, as a
            # command killed by SIGPIPE does, and keep Python's exit-time flush silent.
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return EXIT_BROKEN_PIPE
        except KeyboardInterrupt:
            kept = "finished units are kept; rerun to run the rest"  # a sweep's, as they arrive
            what = kept if args.command == "sweep" else "nothing was written"
            print(f"armvision {args.command}: interrupted; {what}", file=sys.stderr)
            return EXIT_INTERRUPT


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: unwound like Ctrl-C, so the same clean-up runs."""


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """While the command runs, SIGTERM raises :class:`Terminated` (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def terminated(signum: int, frame: object) -> None:
        raise Terminated

    previous = signal.signal(signal.SIGTERM, terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


__all__ = [
    "EXIT_BROKEN_PIPE",
    "EXIT_INTERRUPT",
    "EXIT_TERMINATED",
    "EXIT_USAGE",
    "NAMED_TASK_HELP",
    "TASK_HELP",
    "Terminated",
    "build_parser",
    "main",
]

"""The ``armvision`` command: argparse sub-commands that call the package.

Errors a user can fix (bad numbers, files, folders, a machine without OpenGL) end with one
line on stderr, ``armvision <command>: error: <what is wrong and how to fix it>``, and exit
code 2; an interrupt exits with 130. Nothing is left half-written.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from armvision.io import InputError, to_json
from armvision.robot import VARIANTS, make_arm

EXIT_USAGE = 2
EXIT_INTERRUPT = 130


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line with a pointer to --help."""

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


def _warn(message: str) -> None:
    print(f"armvision: warning: {message}", file=sys.stderr)


def _limits_message(q: np.ndarray, variant: str = "colour") -> str | None:
    arm = make_arm(variant)  # type: ignore[arg-type]
    outside = [
        f"q{i + 1} = {q[i]:g} not in [{arm.lower[i]:.4g}, {arm.upper[i]:.4g}]"
        for i in range(4)
        if not arm.lower[i] - 1e-9 <= q[i] <= arm.upper[i] + 1e-9
    ]
    return "; ".join(outside) if outside else None


# -- commands ------------------------------------------------------------------------------


def _cmd_fk(args: argparse.Namespace) -> int:
    from armvision.kinematics import fk

    q = np.array(args.q)
    outside = _limits_message(q)
    if outside:
        _warn(f"{outside}: outside the joint limits, FK computed anyway")
    print(to_json({"q": q, "ee_base": fk(make_arm(), q)}))
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from armvision.io import AtomicWriter, check_writable_dir
    from armvision.sim.snapshot import snapshot

    q = np.array(args.q)
    outside = _limits_message(q, args.variant)
    if outside:
        raise InputError(f"{outside}: give angles within the joint limits")
    if args.t < 0:
        raise InputError(f"--t must be >= 0 s, got {args.t:g}")
    check_writable_dir(args.out)
    shot = snapshot(q, t=args.t, variant=args.variant, targets=not args.no_targets)
    with AtomicWriter(args.out) as out:
        out.write_image("camera1.png", shot.images[0])
        out.write_image("camera2.png", shot.images[1])
        out.write_json("truth.json", shot.truth.as_dict(args.variant))
    print(f"wrote {Path(args.out) / 'camera1.png'}, camera2.png and truth.json")
    return 0


# -- parser --------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The ``armvision`` argument parser."""
    parser = _Parser(
        prog="armvision",
        description="The two-camera robot vision and control coursework, without ROS.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("fk", help="end-effector position for a joint vector (JSON)")
    p.add_argument(
        "q",
        nargs=4,
        type=_finite_float,
        metavar="Q",
        help="joint angles q1 q2 q3 q4, rad (any finite values)",
    )
    p.set_defaults(func=_cmd_fk)

    p = sub.add_parser("render", help="render both cameras at a joint vector")
    p.add_argument(
        "--q",
        nargs=4,
        type=_finite_float,
        required=True,
        metavar=("Q1", "Q2", "Q3", "Q4"),
        help="joint angles, rad, within limits",
    )
    p.add_argument(
        "--t",
        type=_finite_float,
        default=0.0,
        help="time, s: sets the targets on S(t), B(t) and the light (default 0)",
    )
    p.add_argument("--variant", choices=VARIANTS, default="colour")
    p.add_argument("--no-targets", action="store_true", help="hide the target sphere and box")
    p.add_argument("--out", default="render", help="output folder (default ./render)")
    p.set_defaults(func=_cmd_render)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``armvision`` command line; returns the exit code."""
    from armvision.sim._gl import RenderUnavailable

    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (InputError, RenderUnavailable) as error:
        print(f"armvision {args.command}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"armvision {args.command}: interrupted; nothing was written", file=sys.stderr)
        return EXIT_INTERRUPT


if __name__ == "__main__":
    sys.exit(main())

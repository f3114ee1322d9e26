"""The ``fk``, ``render``, ``estimate`` and ``calibrate`` commands and their options.

One joint vector or one image pair in, one answer out (``calibrate``: a camera file from
many frames); no task is run.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from armvision.cli.options import _cameras, _command, _finite_float, _warn
from armvision.io import InputError, to_json
from armvision.robot import VARIANTS, make_arm


def _limits_message(q: np.ndarray, variant: str = "colour") -> str | None:
    arm = make_arm(variant)  # type: ignore[arg-type]
    outside = [
        f"q{i + 1} = {q[i]:g} not in [{arm.lower[i]:.4g}, {arm.upper[i]:.4g}]"
        for i in range(4)
        if not arm.lower[i] - 1e-9 <= q[i] <= arm.upper[i] + 1e-9
    ]
    return "; ".join(outside) if outside else None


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
    cameras = _cameras(args.cameras)
    check_writable_dir(args.out)
    shot = snapshot(q, t=args.t, variant=args.variant, targets=not args.no_targets, cameras=cameras)
    with AtomicWriter(args.out) as out:
        out.write_image("camera1.png", shot.images[0])
        out.write_image("camera2.png", shot.images[1])
        out.write_json("truth.json", shot.truth.as_dict(args.variant))
    print(f"wrote {Path(args.out) / 'camera1.png'}, camera2.png and truth.json")
    return 0


def _cmd_estimate(args: argparse.Namespace) -> int:
    from armvision.io import read_image
    from armvision.vision.baseline.merge import NoAnswer
    from armvision.vision.estimates import JointEstimate
    from armvision.vision.methods import Vision, method_name

    image1, image2 = read_image(args.cam1), read_image(args.cam2)
    if np.array_equal(image1, image2):
        raise InputError(
            f"{args.cam1} and {args.cam2} hold the same image: give camera 1's and "
            "camera 2's images of one instant"
        )
    black = args.variant == "black"
    method = method_name(args.method)
    if args.fixed_q1 is not None and not -math.pi <= args.fixed_q1 <= math.pi:
        raise InputError(f"--fixed-q1 must be in [-pi, pi], got {args.fixed_q1:g}")
    if method == "seed" and black and args.fixed_q1 not in (None, 0.0):
        raise InputError(
            f"--method {args.method} --variant black: their method assumes q1 = 0 (fixed "
            "yellow and blue pixels); give --fixed-q1 0 or leave it out"
        )
    prev = None
    if args.prev is not None:
        q_prev = np.array(args.prev)
        outside = _limits_message(q_prev, args.variant)
        if outside:
            raise InputError(f"--prev {outside}: give angles within the joint limits")
        prev = JointEstimate.from_q(q_prev, make_arm(args.variant))
    if method == "seed" and args.cameras is not None:
        raise InputError(
            f"--method {args.method} takes no --cameras: their method has a fixed 0.04 m/px "
            "scale, no camera model"
        )
    # The seed method has no q1: 0 unless --fixed-q1 gives it (the method map decides).
    vision = Vision.of(method, args.variant, fixed_q1=args.fixed_q1, cameras=_cameras(args.cameras))
    frames = vision.frames(image1, image2)  # one colour conversion for both, ours
    try:
        estimate = vision.estimate_joints(frames, prev)
        targets = vision.estimate_targets(frames)
    except NoAnswer as why:
        # The seed team's code would crash or hang on these images: it has no answer.
        empty = {"q": None, "ee_base": None, "target_base": None, "box_base": None}
        answer = {**empty, "no_answer": str(why), "method": args.method, "variant": args.variant}
        print(to_json(answer))
        return 0
    output = {**estimate.as_dict(), **targets.as_dict()}
    print(to_json({**output, "method": args.method, "variant": args.variant}))
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from armvision import calibrate

    return calibrate.run(
        args.frames,
        args.out,
        start=args.start,
        fixed_q1=args.fixed_q1,
        max_frames=args.max_frames,
        stream=sys.stdout,
    )


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``fk``, ``render``, ``estimate`` and ``calibrate`` to ``sub``, in that order."""
    p = _command(sub, "fk", "end-effector position for a joint vector (JSON)")
    p.add_argument(
        "q",
        nargs=4,
        type=_finite_float,
        metavar="Q",
        help="joint angles q1 q2 q3 q4, rad (any finite values)",
    )
    p.set_defaults(func=_cmd_fk)

    p = _command(
        sub,
        "render",
        "render both cameras at a joint vector",
        "Writes OUT/camera1.png, OUT/camera2.png (800 x 800) and OUT/truth.json.",
    )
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
    p.add_argument(
        "--variant",
        choices=VARIANTS,
        default="colour",
        help="the arm: colour (coloured joint spheres, default) or black (task 4.3)",
    )
    p.add_argument("--no-targets", action="store_true", help="hide the target sphere and box")
    p.add_argument("--out", default="render", help="output folder (default ./render)")
    p.add_argument(
        "--cameras",
        metavar="FILE",
        help="render with the cameras of this camera file (JSON, see the README; default: "
        "the nominal cameras)",
    )
    p.set_defaults(func=_cmd_render)

    p = _command(
        sub,
        "estimate",
        "estimate the joint angles and the targets from two camera images",
        "Prints JSON: q, ee_base, spheres_base, visible, residual_px, flagged, flags, ee_sigma_m, "
        "target_base, box_base, ...",
    )
    p.add_argument("cam1", metavar="CAM1.png", help="camera 1 image (800 x 800 BGR PNG)")
    p.add_argument("cam2", metavar="CAM2.png", help="camera 2 image")
    p.add_argument(
        "--variant",
        choices=VARIANTS,
        default="colour",
        help="the arm the images show: colour (default) or black (task 4.3)",
    )
    p.add_argument(
        "--prev",
        nargs=4,
        type=_finite_float,
        metavar=("Q1", "Q2", "Q3", "Q4"),
        help="the previous frame's q, rad: continuity for the twin and weak spots",
    )
    p.add_argument(
        "--method",
        choices=("ours", "seed", "baseline"),
        default="ours",
        help="armvision's estimator (default) or the seed team's baseline (seed, or its "
        "alias baseline)",
    )
    p.add_argument(
        "--fixed-q1",
        type=_finite_float,
        metavar="Q1",
        help="hold q1 at this angle, rad (tasks 2.1 and 4.3 have q1 = 0); default: "
        "estimate it (the seed method has no q1: 0 unless given)",
    )
    p.add_argument(
        "--cameras",
        metavar="FILE",
        help="assume the cameras of this camera file, e.g. from armvision calibrate "
        "(default: the nominal cameras)",
    )
    p.set_defaults(func=_cmd_estimate)

    p = _command(
        sub,
        "calibrate",
        "estimate both cameras' poses and focal lengths from images of the arm",
        "FRAMES is a folder whose subfolders each hold camera1.png and camera2.png (what\n"
        "render --out writes) or a ROS 1 bag with the original camera topics. The arm in\n"
        "any poses, no pattern: a bundle adjustment of both cameras and every frame's q over\n"
        "the spheres' silhouettes. Prints each parameter's uncertainty and the residual\n"
        "before and after; refuses (exit 2, nothing written) when the frames cannot\n"
        "determine the cameras.",
    )
    p.add_argument("frames", metavar="FRAMES", help="folder of frame folders, or a ROS 1 bag")
    p.add_argument("--out", required=True, metavar="FILE", help="the camera file to write (JSON)")
    p.add_argument(
        "--start",
        metavar="FILE",
        help="camera file the fit starts from (default: the nominal cameras)",
    )
    p.add_argument(
        "--fixed-q1",
        type=_finite_float,
        metavar="Q1",
        help="q1 of every frame when it is known, rad (the 2.1 trajectory: 0); default: "
        "fitted, and camera 1's turn about the vertical held at the start (q1 = 0 is "
        "invisible)",
    )
    p.add_argument(
        "--max-frames",
        type=int,
        default=40,
        metavar="N",
        help="use at most N frames, evenly spread (default 40)",
    )
    p.set_defaults(func=_cmd_calibrate)

"""The ``armvision`` command: argparse sub-commands that call the package.

Errors a user can fix (bad numbers, files, folders, a machine without OpenGL) end with one
line on stderr, ``armvision <command>: error: <what is wrong and how to fix it>``, and exit
code 2; an interrupt (Ctrl-C) exits with 130 and SIGTERM with 143, both with one line.
Nothing is left half-written.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import NoReturn

import numpy as np

from armvision import __version__
from armvision.camera import Camera
from armvision.io import InputError, to_json
from armvision.robot import VARIANTS, make_arm

EXIT_USAGE = 2
EXIT_INTERRUPT = 130
EXIT_TERMINATED = 128 + signal.SIGTERM
EXIT_BROKEN_PIPE = 128 + signal.SIGPIPE

#: A negative number as argparse should see it: a value, not an option, including the
#: scientific notation ``estimate`` prints (``-2e-05``); argparse's own pattern misses it.
#: ``-inf`` and ``-nan`` too, so that they get the option's own message (not finite).
_NEGATIVE_NUMBER = re.compile(r"^-((\d+\.?\d*|\.\d+)([eE][-+]?\d+)?|inf|infinity|nan)$", re.I)

#: What each task measures, for ``run --help`` (the report gives each its full title).
TASK_HELP = {
    "2.1": "joint angles q2, q3, q4 from the two images",
    "2.2": "target sphere and box positions from the images",
    "3.1": "forward kinematics against vision (10 configurations)",
    "3.2": "closed-loop control: the end effector follows the sphere",
    "4.1": "joint angles q1..q4 from the images",
    "4.2": "closed-loop control keeping clear of the box (null space)",
    "4.3": "joint angles of the all-black arm",
}
#: The tasks run by name only (not part of ``--tasks all``), for ``run --help``.
NAMED_TASK_HELP = {
    "robustness": "every estimator on corrupted images and camera faults (by name only)",
}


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


def _cameras(path: str | None) -> tuple[Camera, ...]:
    """The cameras of a ``--cameras`` file, or the nominal ones (SPEC section 2)."""
    from armvision.camera import CAMERAS
    from armvision.camera_file import read_cameras

    return CAMERAS if path is None else read_cameras(path)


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


def _cmd_run(args: argparse.Namespace) -> int:
    from armvision.corruptions import Condition
    from armvision.tasks.fk_table import parse_configs
    from armvision.tasks.runner import check_duration, parse_tasks, run

    names = parse_tasks(args.tasks)
    check_duration(args.duration)
    methods = _plugin_methods(args)
    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {args.jobs}")
    options: dict[str, object] = {}
    if args.configs is not None:
        options["configs"] = str(parse_configs(args.configs))
        if "3.1" not in names:
            _warn("--configs only changes task 3.1, which this run does not include")
    if args.corrupt is not None:
        try:
            options["corrupt"] = Condition.parse(args.corrupt).name
        except ValueError as error:
            raise InputError(f"--corrupt: {error}") from None
        if names == ["robustness"]:
            _warn("--corrupt does not change task robustness, which corrupts its own images")
    for key, path in (("cameras", args.cameras), ("estimator_cameras", args.estimator_cameras)):
        if path is not None:
            _cameras(path)  # checked here, read again by each task
            options[key] = str(Path(path).resolve())
    if args.refine_cameras:
        options["refine_cameras"] = True
        if not {"3.2", "4.2"} & set(names):
            _warn("--refine-cameras only changes the closed loops (3.2, 4.2)")
    run(
        names,
        args.out,
        duration=args.duration,
        seed=args.seed,
        force=args.force,
        jobs=args.jobs,
        options=options,
        record=args.record,
        record_image_every=args.record_image_every,
        rerun=args.rerun,
        rerun_image_every=args.rerun_image_every,
        methods=methods,
        method_timeout=args.method_timeout,
        stream=None if args.quiet else sys.stderr,
    )
    return 0


def _plugin_methods(args: argparse.Namespace, builtin: frozenset[str] = frozenset()) -> tuple:
    """The ``--method`` plug-ins (values not in ``builtin``), each imported and checked.

    Raises InputError for a bad one or a ``--method-timeout`` that is not positive.
    """
    from armvision.plugins import methods_from_args

    if not args.method_timeout > 0:
        raise InputError(f"--method-timeout must be > 0 s, got {args.method_timeout:g}")
    return methods_from_args([v for v in args.method or () if v not in builtin])


def _cmd_replay(args: argparse.Namespace) -> int:
    from armvision import replay

    out = replay.check_out(args.out)  # before reading the bag
    if args.rerun is not None:
        from armvision.rerun_log import check_recording

        check_recording(args.rerun, args.rerun_image_every)
    settings = replay.ReplaySettings(
        pair_tolerance_s=args.pair_tolerance,
        prior=args.prior,
        variant=args.variant,
        fixed_q1=args.fixed_q1,
    )
    plugins = _plugin_methods(args, replay.BUILTIN)
    methods = replay.resolve_methods(
        args.method, settings, replay.plugin_resolver(plugins, args.method_timeout)
    )
    jobs = replay.default_jobs() if args.jobs is None else args.jobs
    result = replay.replay(args.bag, methods, settings, jobs=jobs)
    written = replay.write(result, out)
    print(replay.summary(result, written))
    if args.rerun is not None:
        from armvision.replay.rerun import write_rerun

        shown = next(iter(result.methods))
        write_rerun(result, args.rerun, method=shown, image_every=args.rerun_image_every)
        print(f"wrote {args.rerun} ({shown}'s estimates; open it with: rerun {args.rerun})")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from armvision.sweep.cluster import SweepInterrupted
    from armvision.sweep.drive import run_sweep
    from armvision.sweep.plan import make_spec
    from armvision.tasks.fk_table import parse_configs

    if args.duration <= 0:
        raise InputError(f"--duration must be > 0 s, got {args.duration:g}")
    if args.cpus is not None and (args.cpus < 1 or args.address is not None):
        raise InputError(
            "--cpus must be at least 1, and applies only without --address"
            if args.cpus < 1
            else "--cpus applies only without --address (a cluster has its own CPUs)"
        )
    options = {}
    if args.configs is not None:
        options["configs"] = str(parse_configs(args.configs))
    # Imported and checked here, before Ray starts; the workers get each part's target
    # made absolute, so a file.py plug-in is found whatever their working folder.
    plugins = [f"{m.name}={part.target}" for m in _plugin_methods(args) for part in m.parts]
    spec = make_spec(
        args.tasks,
        args.seeds,
        methods=args.methods,
        robustness=args.robustness,
        duration=args.duration,
        options=options,
        plugins=plugins,
        method_timeout=args.method_timeout,
    )
    try:
        outcome = run_sweep(
            spec,
            args.out,
            address=args.address,
            cpus=args.cpus,
            stream=None if args.quiet else sys.stderr,
        )
    except SweepInterrupted as stop:
        print(
            f"armvision sweep: interrupted; {stop.kept} of {stop.total} units are kept in "
            f"{Path(args.out) / 'units'}: rerun the same command to run the rest",
            file=sys.stderr,
        )
        return EXIT_INTERRUPT
    failed = outcome.run.failed
    if failed:
        first = min(failed)
        print(
            f"armvision sweep: {len(failed)} units failed (first: {first.key}: "
            f"{failed[first]}); the figures cover the others; rerun to retry them",
            file=sys.stderr,
        )
        return 1
    return 0


def _cmd_ros(args: argparse.Namespace) -> int:
    if args.ros_command == "world":
        from armvision.ros import world

        return world.run(
            args.variant,
            target_motion=not args.no_target_motion,
            real_time_factor=args.real_time_factor,
            cameras=args.cameras,
            rerun=args.rerun,
            rerun_image_every=args.rerun_image_every,
        )
    if args.ros_command == "estimate":
        from armvision.ros import estimate

        return estimate.run(
            args.variant,
            rerun=args.rerun,
            rerun_image_every=args.rerun_image_every,
            cameras=args.cameras,
            refine_cameras=args.refine_cameras,
        )
    from armvision.ros import follower

    return follower.run(avoid_box=args.avoid_box, rerun=args.rerun)


# -- parser --------------------------------------------------------------------------------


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


def _plugin_options(p: argparse.ArgumentParser) -> None:
    """``--method`` and ``--method-timeout``: your own methods beside ours and the seed's."""
    from armvision.plugins import DEFAULT_TIMEOUT_S, ENTRY_POINT_GROUP

    p.add_argument(
        "--method",
        action="append",
        default=[],
        metavar="NAME[=MODULE:FACTORY]",
        help="also run your own method, keyed NAME in the report: a factory (no arguments) "
        "returning a joint estimator, a target detector or a controller (package.module:"
        f"factory or file.py:factory; NAME alone: an installed {ENTRY_POINT_GROUP} entry "
        "point); repeat for more, or for one NAME's joint estimator and controller",
    )
    p.add_argument(
        "--method-timeout",
        type=_finite_float,
        default=DEFAULT_TIMEOUT_S,
        metavar="S",
        help="a plug-in call that takes longer is a failed frame, s "
        f"(default {DEFAULT_TIMEOUT_S:g})",
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``armvision`` argument parser."""
    parser = _Parser(
        prog="armvision",
        description="The two-camera robot vision and control coursework, without ROS.",
    )
    parser.add_argument("--version", action="version", version=f"armvision {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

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

    p = _command(
        sub,
        "run",
        "run coursework tasks and write their results",
        "Writes OUT/report.html, OUT/report.md, OUT/summary.json and OUT/<task>/. The tasks:\n"
        + "".join(f"  {name}  {what}\n" for name, what in TASK_HELP.items())
        + "".join(f"  {name}  {what}\n" for name, what in NAMED_TASK_HELP.items()),
    )
    p.add_argument("--out", default="results", help="output folder (default ./results)")
    p.add_argument(
        "--tasks",
        default="all",
        help="comma-separated task names, e.g. 2.1,4.1, of "
        + ", ".join(TASK_HELP)
        + " (default: all), and "
        + ", ".join(NAMED_TASK_HELP)
        + " (by name only)",
    )
    p.add_argument(
        "--duration",
        type=_finite_float,
        default=60.0,
        help="simulated seconds per timed task (default 60)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="seed of the run's randomness (random configurations, placements), an integer "
        ">= 0 (default 0)",
    )
    p.add_argument(
        "--force", action="store_true", help="write into an --out folder that holds other files"
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="tasks run at once, one process each (default: CPU cores, at most 2)",
    )
    p.add_argument(
        "--configs",
        default=None,
        metavar="WHICH",
        help="task 3.1's configurations: 'excerpt' (the report excerpt's 10, default) or "
        "'random:N' (N seeded random ones, none with a joint near zero)",
    )
    p.add_argument(
        "--corrupt",
        default=None,
        metavar="FAMILY-SEVERITY",
        help="corrupt every camera image before any method sees it, e.g. jpeg-3 or "
        "gaussian_noise-1 (the robustness benchmark's families, severity 1 to 5; each "
        "camera its own stream from --seed; default: clean images)",
    )
    p.add_argument(
        "--record",
        metavar="FILE.bag",
        help="write a ROS 1 bag of the closed-loop task (else the first camera task) under "
        "the original topic names",
    )
    p.add_argument(
        "--record-image-every",
        type=int,
        default=6,
        metavar="N",
        help="keep every N-th frame's camera images in the bag (default 6: 5 Hz)",
    )
    p.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="write a Rerun recording of the same task (3D world, cameras, time series; "
        "needs armvision[rerun]; open it with: rerun FILE.rrd)",
    )
    p.add_argument(
        "--rerun-image-every",
        type=int,
        default=2,
        metavar="N",
        help="log every N-th frame's camera images to the Rerun recording (default 2: 15 Hz)",
    )
    _plugin_options(p)
    p.add_argument(
        "--cameras",
        metavar="FILE",
        help="the world renders with the cameras of this camera file (default: nominal); "
        "the estimators still assume the nominal ones unless --estimator-cameras is given",
    )
    p.add_argument(
        "--estimator-cameras",
        metavar="FILE",
        help="armvision's estimators assume the cameras of this camera file (e.g. from "
        "armvision calibrate) while the world renders its own (default: nominal)",
    )
    p.add_argument(
        "--refine-cameras",
        action="store_true",
        help="the closed loops (3.2, 4.2) refine the cameras they assume from the frames "
        "they see when their estimates are flagged (a knocked camera is recovered); "
        "metrics.json's camera_refinements lists every attempt",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_run)

    p = _command(
        sub,
        "replay",
        "run the estimators over a recorded ROS 1 bag and score them on its truth",
        "Reads /camera1/robot/image_raw and /camera2/robot/image_raw (sensor_msgs/Image, or\n"
        "CompressedImage on .../compressed), pairs them by header stamp and writes\n"
        "estimates.csv, joints.png, targets.png and metrics.json to --out (scored when the\n"
        "bag has /robot/joint_states or the target commands).",
    )
    p.add_argument("bag", metavar="BAG", help="a ROS 1 bag (rosbag record, armvision run --record)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the results")
    p.add_argument(
        "--method",
        action="append",
        metavar="NAME[=MODULE:FACTORY]",
        help="a method to replay: ours, seed (baseline), or your own joint estimator or "
        "target detector as for run --method (NAME=package.module:factory, file.py:factory, "
        "or an installed NAME); repeatable; default: ours and seed",
    )
    p.add_argument(
        "--method-timeout",
        type=_finite_float,
        default=10.0,
        metavar="S",
        help="a plug-in call that takes longer is a failed frame, s (default 10)",
    )
    p.add_argument(
        "--variant",
        choices=VARIANTS,
        default="colour",
        help="the arm in the images: colour (default) or black",
    )
    p.add_argument(
        "--fixed-q1",
        type=_finite_float,
        metavar="Q1",
        help="hold q1 at this angle, rad (tasks 2.1 and 4.3: 0); default: estimate it",
    )
    p.add_argument(
        "--prior",
        choices=("previous", "command"),
        default="previous",
        help="each estimate's prior: the previous one (default), or the previous one moved "
        "on by the bag's joint commands, as the closed loop does (repeats a 3.2/4.2 run; "
        "closed-loop bags only: in an open-loop bag such as 2.1's the commands are the answer)",
    )
    p.add_argument(
        "--pair-tolerance",
        type=_finite_float,
        default=0.5 / 30.0,
        metavar="S",
        help="largest stamp difference of a paired camera 1 and camera 2 image, s "
        "(default half a frame at 30 Hz)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        help="processes (default: up to 2 cores); the pairs are split in time",
    )
    p.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="also write a Rerun recording: the images, the first --method's estimates and "
        "the bag's truth (needs armvision[rerun]; open it with: rerun FILE.rrd)",
    )
    p.add_argument(
        "--rerun-image-every",
        type=int,
        default=2,
        metavar="N",
        help="log every N-th pair's images to the Rerun recording (default 2)",
    )
    p.set_defaults(func=_cmd_replay)

    p = _command(
        sub,
        "sweep",
        "run tasks over many seeds on Ray (this machine or a cluster) and report each "
        "figure's mean and 95-percent interval (needs the cluster extra)",
    )
    p.add_argument("--out", required=True, help="the sweep folder (kept units, the figures)")
    p.add_argument(
        "--tasks", default="all", help="comma-separated task names, e.g. 2.1,4.1 (default: all)"
    )
    p.add_argument(
        "--seeds", type=int, required=True, metavar="N", help="run seeds 0 .. N-1 (N >= 1)"
    )
    p.add_argument(
        "--methods",
        default=None,
        help="comma-separated methods to report: ours, seed and the --method NAMEs "
        "(default: all of them)",
    )
    _plugin_options(p)
    p.add_argument(
        "--robustness",
        default=None,
        metavar="FAMILIES",
        help="comma-separated image-corruption conditions besides the clean images: a "
        "family (all five severities, e.g. jpeg) or FAMILY-SEVERITY (e.g. jpeg-3); the "
        "families are those of run --tasks robustness",
    )
    p.add_argument(
        "--duration",
        type=_finite_float,
        default=60.0,
        help="simulated seconds per timed task (default 60)",
    )
    p.add_argument(
        "--configs",
        default=None,
        metavar="WHICH",
        help="task 3.1's configurations: 'excerpt' (default; the same for every seed) or "
        "'random:N' (N random ones per seed)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="join a Ray cluster: auto, HOST:PORT or ray://HOST:PORT (default: start Ray "
        "on this machine with its cores)",
    )
    p.add_argument(
        "--cpus", type=int, default=None, help="without --address: CPUs Ray uses (default: all)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=_cmd_sweep)

    p = _command(
        sub,
        "ros",
        "ROS 1 nodes: world, estimator, follower (needs Debian's rospy; see docs/ros.md)",
    )
    ros = p.add_subparsers(dest="ros_command", required=True, parser_class=_Parser)
    r = _command(ros, "world", "the world in real time on the original topics (cameras, joints)")
    r.add_argument(
        "--variant",
        choices=VARIANTS,
        default="colour",
        help="the arm: colour (default) or black (task 4.3)",
    )
    r.add_argument(
        "--no-target-motion",
        action="store_true",
        help="keep the sphere and box still until commanded (default: on S(t), B(t))",
    )
    r.add_argument(
        "--real-time-factor",
        type=_real_time_factor,
        default=1.0,
        metavar="F",
        help="seconds of the world's time per wall-clock second, in (0, 1] (default 1: real "
        "time; below 1, slow motion, stamps included)",
    )
    r.add_argument(
        "--cameras",
        metavar="FILE",
        help="render with this camera file's cameras (default: nominal)",
    )
    r.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="also log the world's truth (arm, target, box, cameras and their images) to a "
        "Rerun recording, finished at shutdown (needs armvision[rerun]; open it with: rerun "
        "FILE.rrd)",
    )
    r.add_argument(
        "--rerun-image-every",
        type=int,
        default=2,
        metavar="N",
        help="log every N-th camera frame's images (default 2)",
    )
    r = _command(
        ros, "estimate", "joint state, target and box from the two camera topics (/armvision/...)"
    )
    r.add_argument("--variant", choices=VARIANTS, default="colour", help="the arm the images show")
    r.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="also log what the node sees and estimates to a Rerun recording, finished at "
        "shutdown (needs armvision[rerun]; open it with: rerun FILE.rrd)",
    )
    r.add_argument(
        "--rerun-image-every",
        type=int,
        default=2,
        metavar="N",
        help="log every N-th image pair's images (default 2)",
    )
    r.add_argument(
        "--cameras",
        metavar="FILE",
        help="assume this camera file's cameras, e.g. from armvision calibrate (default: nominal)",
    )
    r.add_argument(
        "--refine-cameras",
        action="store_true",
        help="refine the assumed cameras from the pairs the node sees when its estimates are "
        "flagged (a knocked camera is recovered; colour arm only)",
    )
    r = _command(ros, "follow", "the closed-loop controller: estimates in, joint commands out")
    r.add_argument(
        "--avoid-box", action="store_true", help="keep the arm clear of the box (task 4.2)"
    )
    r.add_argument(
        "--rerun",
        metavar="FILE.rrd",
        help="also log the joint commands and the estimated end effector's distance to the "
        "sphere to a Rerun recording, finished at shutdown (needs armvision[rerun])",
    )
    p.set_defaults(func=_cmd_ros)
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


if __name__ == "__main__":
    sys.exit(main())

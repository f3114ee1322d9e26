"""The ``run``, ``replay`` and ``sweep`` commands and their options.

Each runs the estimators (and controllers) over many frames and writes a results
folder: the coursework tasks, a recorded bag, the tasks over many seeds on Ray. They
share the ``--method`` plug-in options.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from armvision.cli.options import EXIT_INTERRUPT, _cameras, _command, _finite_float, _warn
from armvision.io import InputError
from armvision.robot import VARIANTS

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


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``run``, ``replay`` and ``sweep`` to ``sub``, in that order."""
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

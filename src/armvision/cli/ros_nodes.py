"""The ``ros`` command: the ROS 1 nodes (world, estimator, follower) and their options.

rospy is imported only when a node starts (``armvision.ros``), so the rest of the
command line runs without ROS.
"""

from __future__ import annotations

import argparse

from armvision.cli.options import _command, _Parser, _real_time_factor
from armvision.robot import VARIANTS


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


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``ros`` and its sub-commands ``world``, ``estimate`` and ``follow`` to ``sub``."""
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

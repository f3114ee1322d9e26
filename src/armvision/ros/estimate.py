"""``armvision ros estimate``: joint angles (and targets) from the two camera topics.

The node pairs the two cameras' images by their stamps (message_filters'
TimeSynchronizer: exact stamps, as the world and Gazebo both stamp a pair alike),
estimates from each pair and publishes with the pair's stamp:

- the joint state on :data:`~armvision.ros.interface.ESTIMATED_JOINT_STATE_TOPIC`
  (sensor_msgs/JointState, the original joint names),
- the target sphere's and the box's centres on :data:`~armvision.ros.interface.TARGET_TOPIC`
  and :data:`~armvision.ros.interface.BOX_TOPIC` (geometry_msgs/PointStamped, base
  frame), each only when it was found (published before the joint state),
- whether to trust them on :data:`~armvision.ros.interface.ESTIMATE_FLAGS_TOPIC`
  (std_msgs/String, one JSON object per pair: :func:`flags_record`), since neither
  JointState nor PointStamped has a field for it, and the end effector with its
  uncertainty on :data:`~armvision.ros.interface.EE_TOPIC`
  (geometry_msgs/PoseWithCovarianceStamped, the covariance from ``ee_sigma_m``).

Each camera's own stamp goes to the estimators (:mod:`armvision.vision.timing`): a
camera that repeats its image or whose stamp does not advance makes the estimates
``stale``.

The estimators are the ones :mod:`armvision.vision.methods` gives for the variant
(armvision's; the colour arm's joint estimator and the target detector share one colour
conversion per image, as in the tasks; the black arm's estimator, q1 estimated too,
reads the images itself).

With ``--rerun FILE.rrd`` the node also logs what it sees and estimates to a Rerun
recording (:func:`log_pair`; the images, the estimated arm and targets in 3D, their
overlay on the images, residuals and flags, on the pairs' stamps), written under a
temporary name as it goes and put in place, finished, when the node shuts down.

rospy delivers each camera in its own thread; the pairs go through a queue to one worker
(the estimators carry the previous estimate, so pairs must be taken in order). When
the worker falls :data:`MAX_BACKLOG` pairs behind it drops the oldest and says so, in its
log and in the next flags record's ``pairs_skipped`` (camera 1's frames since the previous
record that got none, from ``header.seq``: whatever lost them).

:class:`PairEstimator` is the node's work without ROS (bytes in, estimates out);
:func:`run` wires it to rospy.
"""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armvision.camera import Camera
from armvision.rerun_log import RerunLogger, check_recording
from armvision.robot import Variant
from armvision.ros.interface import (
    BOX_TOPIC,
    CAMERA_TOPICS,
    EE_TOPIC,
    ESTIMATE_FLAGS_TOPIC,
    ESTIMATED_JOINT_STATE_TOPIC,
    IMAGE_BUFF_SIZE,
    TARGET_TOPIC,
    RawImage,
    image_from_bytes,
)
from armvision.vision.estimates import (
    JointEstimate,
    JointsFromImages,
    NoRobotError,
    TargetEstimate,
    TargetsFromImages,
)
from armvision.vision.methods import Vision, joint_estimator, target_detector
from armvision.vision.refine import CameraRefiner

Array = np.ndarray

#: Pairs waiting for the worker beyond which the oldest are dropped: 1 s of frames (about
#: 115 MB of images), so a machine busy for a moment delays estimates instead of losing them.
MAX_BACKLOG = 30
#: A gap between pairs longer than this (s), or a stamp going back, starts afresh: the
#: previous estimate says nothing about the arm any more (e.g. the world restarted).
MAX_GAP = 1.0


@dataclass(frozen=True)
class PairEstimate:
    """What one image pair gave.

    Attributes
    ----------
    joints : JointEstimate or None
        None when the images show no arm.
    targets : TargetEstimate
        The sphere and the box (each None when not found).
    warning : str
        Why the joints are missing; empty when they are not.
    """

    joints: JointEstimate | None
    targets: TargetEstimate
    warning: str = ""


class PairEstimator:
    """Estimates from successive image pairs, carrying the previous estimate.

    Parameters
    ----------
    joints : JointsFromImages, optional
        Default: armvision's colour-arm estimator
        (:func:`~armvision.vision.methods.joint_estimator`).
    targets : TargetsFromImages, optional
        Default: armvision's target detector.
    max_gap : float
        s; see :data:`MAX_GAP`.
    refiner : CameraRefiner, optional
        Refines the cameras from the pairs seen (:mod:`armvision.vision.refine`); when
        it changes them, armvision's colour estimators are rebuilt with the new ones
        (so give it only with those).
    """

    def __init__(
        self,
        joints: JointsFromImages | None = None,
        targets: TargetsFromImages | None = None,
        *,
        max_gap: float = MAX_GAP,
        refiner: CameraRefiner | None = None,
    ) -> None:
        self.refiner = refiner
        self.vision = Vision(
            joint_estimator() if joints is None else joints,
            target_detector() if targets is None else targets,
        )
        self.max_gap = max_gap
        self._prev: JointEstimate | None = None
        self._prev_targets: TargetEstimate | None = None
        self._t_prev: float | None = None

    def estimate(
        self, raw1: RawImage, raw2: RawImage, t: float, t2: float | None = None
    ) -> PairEstimate:
        """Estimate from camera 1's and camera 2's images taken at ``t`` and ``t2`` (s).

        ``t2`` is camera 2's own stamp (default ``t``): the estimators model a lag
        between the two and flag a stamp that did not advance (``stale``).

        Raises
        ------
        ValueError
            An image is not an 800 x 800 bgr8 (or rgb8) image.
        """
        stamps = (t, t if t2 is None else t2)
        frames = self.vision.frames(image_from_bytes(raw1), image_from_bytes(raw2), stamps)
        if self._t_prev is not None and not 0 < t - self._t_prev <= self.max_gap:
            self._prev, self._prev_targets = None, None
        self._t_prev = t
        targets = self.vision.estimate_targets(frames, self._prev_targets)
        self._prev_targets = targets
        try:
            joints = self.vision.estimate_joints(frames, self._prev)
        except NoRobotError as error:
            if self.refiner is not None:
                self.refiner.update(frames.images, None)
            return PairEstimate(None, targets, str(error))
        self._prev = joints
        if self.refiner is not None and self.refiner.update(frames.images, joints):
            cams = self.refiner.cameras
            self.vision = Vision(
                joint_estimator("ours", cameras=cams), target_detector("ours", cams)
            )
        return PairEstimate(joints, targets)


def flags_record(
    result: PairEstimate, stamps: tuple[float, float], pairs_skipped: int = 0
) -> dict[str, Any]:
    """What :data:`~armvision.ros.interface.ESTIMATE_FLAGS_TOPIC` says about one pair.

    Keys: ``stamps`` (camera 1's and camera 2's, s); ``joints`` (None when no arm was
    seen, with ``warning`` saying why), else ``flagged``, ``flags``, ``ee_sigma_m``
    (None: not finite), ``stale`` and ``residual_px``; ``target`` and ``box``: ``found``,
    ``flagged`` (not found, stale, or the detector's own ``target_flagged`` /
    ``box_flagged`` where it has them), ``sigma_m`` (its ``target_sigma_m`` /
    ``box_sigma_m``, None where it has none) and ``stale``; ``pairs_skipped``: camera 1's
    frames since the previous record that got none (:func:`frames_skipped`: the node fell
    behind, or a pair was incomplete or refused), 0 when it kept up.
    """

    def number(x: Any) -> float | None:
        return None if x is None or not np.isfinite(x) else float(x)

    targets = result.targets
    stale_targets = bool(getattr(targets, "stale", False))
    objects = {}
    for name, p in (("target", targets.target_base), ("box", targets.box_base)):
        own = bool(getattr(targets, f"{name}_flagged", False))
        objects[name] = {
            "found": p is not None,
            "flagged": p is None or own or stale_targets,
            "sigma_m": number(getattr(targets, f"{name}_sigma_m", None)),
            "stale": stale_targets,
        }
    joints: dict[str, Any] | None = None
    if result.joints is not None:
        j = result.joints
        joints = {
            "flagged": bool(j.flagged),
            "flags": list(j.flags),
            "ee_sigma_m": number(j.ee_sigma_m),
            "stale": "stale" in j.flags,
            "residual_px": number(j.residual_px),
        }
    return {
        "stamps": [float(s) for s in stamps],
        "joints": joints,
        "warning": result.warning,
        **objects,
        "pairs_skipped": int(pairs_skipped),
    }


def frames_skipped(seq: int, previous: int | None) -> int:
    """Camera frames between two ``header.seq`` of one publisher that were not taken.

    0 for the first frame, and where ``seq`` does not advance (a publisher restarted
    counts afresh).

    >>> frames_skipped(12, 9), frames_skipped(10, 9), frames_skipped(3, 9), frames_skipped(5, None)
    (2, 0, 0, 0)
    """
    return 0 if previous is None or seq <= previous else seq - previous - 1


def log_pair(
    log: RerunLogger, raw1: RawImage, raw2: RawImage, t: float, result: PairEstimate
) -> None:
    """Log one pair's images and what the node estimated from them at ``t`` (s)."""
    log.frame(
        t,
        images=(image_from_bytes(raw1), image_from_bytes(raw2)),
        joint=result.joints,
        targets=result.targets,
    )


def run(
    variant: Variant = "colour",
    *,
    rerun: str | Path | None = None,
    rerun_image_every: int = 2,
    cameras: str | Path | None = None,
    refine_cameras: bool = False,
) -> int:
    """Run the estimator node until shutdown; exit code.

    ``refine_cameras``: refine the assumed cameras online (:class:`CameraRefiner`;
    colour arm only), logging every accepted refinement.

    ``variant`` is the arm the images show: the colour arm, or the black arm of task 4.3
    (:class:`~armvision.vision.black.BlackJointEstimator`, q1 estimated too). ``rerun``:
    also log to this Rerun recording (``.rrd``), its images every ``rerun_image_every``-th
    pair. ``cameras``: a camera file the estimators assume (default: the nominal cameras).

    Raises
    ------
    RosUnavailable, NoMaster
        rospy is missing, or no master answers.
    InputError
        A bad ``rerun`` path, no Rerun SDK, or a bad camera file (checked before anything
        starts).
    """
    from armvision.camera import CAMERAS
    from armvision.camera_file import read_cameras
    from armvision.io import InputError

    assumed = CAMERAS if cameras is None else read_cameras(cameras)
    if refine_cameras and variant != "colour":
        raise InputError("--refine-cameras works on the colour arm only (drop it or --variant)")
    from armvision.ros import import_rospy
    from armvision.ros.node import check_master

    final = None if rerun is None else check_recording(rerun, rerun_image_every)
    rospy = import_rospy()
    check_master()
    log = None
    if final is not None:
        log = RerunLogger(
            final,
            variant=variant,
            cameras=assumed,  # the node knows no others: the camera file's when given
            image_every=rerun_image_every,
            application="armvision_ros",
            atomic=True,  # under a temporary name until the node finishes
        )
    try:
        return _serve(rospy, variant, log, assumed, refine_cameras)
    finally:
        if log is not None:
            log.close()  # what was logged up to the shutdown (Ctrl-C), finished, in place
            rospy.loginfo("armvision estimate: %d pairs logged to %s", log.frames, final)


def _serve(
    rospy: Any,
    variant: Variant,
    log: RerunLogger | None,
    assumed: tuple[Camera, ...],
    refine: bool = False,
) -> int:
    """The node's loop, until shutdown."""
    import message_filters
    from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import String

    from armvision.ros.node import (
        ee_pose_msg,
        flags_msg,
        init_node,
        joint_state_msg,
        point_msg,
        raw_image,
        shutting_down,
    )

    estimator = PairEstimator(
        joint_estimator("ours", variant, cameras=assumed),
        target_detector("ours", assumed),
        refiner=CameraRefiner(assumed) if refine else None,
    )
    init_node("armvision_estimate")
    joints_pub = rospy.Publisher(ESTIMATED_JOINT_STATE_TOPIC, JointState, queue_size=10)
    target_pub = rospy.Publisher(TARGET_TOPIC, PointStamped, queue_size=10)
    box_pub = rospy.Publisher(BOX_TOPIC, PointStamped, queue_size=10)
    flags_pub = rospy.Publisher(ESTIMATE_FLAGS_TOPIC, String, queue_size=10)
    ee_pub = rospy.Publisher(EE_TOPIC, PoseWithCovarianceStamped, queue_size=10)
    pairs: queue.Queue[tuple[Any, Any]] = queue.Queue()
    cameras = [
        message_filters.Subscriber(topic, Image, queue_size=10, buff_size=IMAGE_BUFF_SIZE)
        for topic in CAMERA_TOPICS
    ]
    sync = message_filters.TimeSynchronizer(cameras, queue_size=30)
    sync.registerCallback(lambda m1, m2: pairs.put((m1, m2)))
    rospy.loginfo(
        "armvision estimate: pairing %s; publishing %s, %s, %s, %s and %s",
        " and ".join(CAMERA_TOPICS),
        ESTIMATED_JOINT_STATE_TOPIC,
        TARGET_TOPIC,
        BOX_TOPIC,
        EE_TOPIC,
        ESTIMATE_FLAGS_TOPIC,
    )
    done = dropped = 0
    last_seq: int | None = None  # camera 1's header.seq of the last pair given a record
    start = time.time()
    while not rospy.is_shutdown():
        try:
            m1, m2 = pairs.get(timeout=0.1)
        except queue.Empty:
            continue
        while pairs.qsize() > MAX_BACKLOG:
            m1, m2 = pairs.get()
            dropped += 1
            rospy.logwarn_throttle(
                1.0, "armvision estimate: behind the cameras, dropped %d pairs so far", dropped
            )
        stamp = m1.header.stamp
        stamps = (stamp.to_sec(), m2.header.stamp.to_sec())
        raw1, raw2 = raw_image(m1), raw_image(m2)
        try:
            result = estimator.estimate(raw1, raw2, *stamps)
        except ValueError as error:
            rospy.logwarn_throttle(5.0, "armvision estimate: ignored an image pair: %s", error)
            continue
        if log is not None:
            log_pair(log, raw1, raw2, stamp.to_sec(), result)
        if result.warning:
            rospy.logwarn_throttle(5.0, "armvision estimate: %s", result.warning)
        try:
            # Targets first: a follower steps on the joint state.
            if result.targets.target_base is not None:
                target_pub.publish(point_msg(stamp, result.targets.target_base))
            if result.targets.box_base is not None:
                box_pub.publish(point_msg(stamp, result.targets.box_base))
            # Then how far to trust them, before the joint state a follower steps on.
            seq = int(m1.header.seq)
            flags_pub.publish(
                flags_msg(flags_record(result, stamps, frames_skipped(seq, last_seq)))
            )
            last_seq = seq
            if result.joints is not None:
                ee_pub.publish(ee_pose_msg(stamp, result.joints.ee_base, result.joints.ee_sigma_m))
                joints_pub.publish(joint_state_msg(stamp, result.joints.q))
                done += 1
        except Exception:  # a publish racing the shutdown thread may fail any way
            if shutting_down():
                break
            raise
    rospy.loginfo(
        "armvision estimate: %d pairs estimated in %.1f s, %d dropped",
        done,
        time.time() - start,
        dropped,
    )
    return 0

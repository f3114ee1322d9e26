"""Replaying a ROS 1 bag: the estimators over recorded camera images, scored on its truth.

``armvision replay BAG --out DIR`` reads the two cameras of a bag (the original Gazebo
system's, a ``rosbag record`` of ``armvision ros world``, or ``armvision run --record``'s),
pairs them by header stamp, runs each method's joint estimator and target detector
(:mod:`armvision.vision.methods`) over the pairs in time order, and writes what they
estimated (``estimates.csv``, ``joints.png``, ``targets.png``) and, when the bag holds the
truth, how far off they were (``metrics.json``), all at once (:class:`~armvision.io.AtomicWriter`).

Camera topics (either transport, per camera; raw preferred when a bag has both):

==============================================  ===========================================
``/cameraN/robot/image_raw``                    sensor_msgs/Image, ``bgr8`` or ``rgb8``
``/cameraN/robot/image_raw/compressed``         sensor_msgs/CompressedImage, JPEG or PNG
==============================================  ===========================================

**Pairing.** The original's two camera nodes publish on their own, so a camera-2 image
can reach the bag a few frames after its camera-1 partner, and a frame of either can be
missing. Messages are read in bag order; each camera-1 image is paired with the camera-2
image nearest in header stamp within ``pair_tolerance_s`` (default half a frame at 30 Hz)
once every camera-2 image that could be nearer has been read; images without a partner
are counted, not estimated. Each camera's stamps must increase (a publisher that does not
stamp its images, or a bag of two runs, is refused with a message saying so).

**Truth** (for scoring only; the estimators never see it): ``/robot/joint_states``
(matched by the original's joint names, interpolated to the pair's stamp), the sphere and
box from ``/armvision/truth/{target,box}`` when the bag has them (``armvision ros
world``), else from the targets' position commands (``/target/...``, ``/target2/...``,
world frame, held from the last one sent by the pair's stamp; the box's y command less its
0.3 m offset; commands have no stamp, so their bag time is put on the stamps' clock by
the least difference of the images' bag times and stamps).
A bag written by armvision also holds armvision's own estimates
(``/armvision/joint_states_estimated``, ``/armvision/target``, ``/armvision/box``):
``metrics.json`` then says how far the replay's ``ours`` is from them. Stamped truth and
recorded estimates are taken at the pair's stamp, nearest within the pair tolerance.

**Priors.** Each estimator gets its own previous answer for the pair before as its prior
(``prior="previous"``). ``prior="command"`` instead moves that answer on by the joint
commands recorded in the bag, as armvision's closed loop does (the controller's own
command, which the joints' position controllers carry out), with the loop's fit settings:
the replay of a closed-loop run (tasks 3.2, 4.2) then repeats its estimates.

**Throughput** (``benchmarks/bench_replay.py``). Uncompressed bags are read in place
(a memory map; raw images are views of its bytes, not copies) rather than copied out
message by message; a thread reads, pairs and decodes ahead of the estimators. With
``jobs > 1`` the pairs are split in time (:func:`run_parallel`): each extra process,
once started, takes a contiguous span of the bag's end and reads its pairs itself, so
no image crosses processes. A method with memory (armvision's: its previous estimate
is its prior) warms up on :data:`WARM_UP_PAIRS` pairs before its span, and where two
spans meet the later one's estimates of :data:`OVERLAP_PAIRS` pairs must agree with the
earlier one's within :data:`JOIN_TOLERANCE` (measured: 1e-14 rad), else that span is
estimated again from where the earlier left off; so a replay in several processes
gives a 1-process replay's estimates to within that tolerance. With ``prior="command"``
(the replay of a closed loop, which repeats its estimates exactly) methods with memory
stay in one process; plug-ins, which may remember more than their previous answer,
always do.
"""

from armvision.replay.bag import (
    BagTopics,
    Pair,
    Pairer,
    bag_topics,
    decode_image,
    read_pairs,
)
from armvision.replay.estimating import (
    PREFETCH,
    MethodSeries,
    Span,
    run_parallel,
)
from armvision.replay.methods import (
    BUILTIN,
    DEFAULT_METHODS,
    ReplayMethod,
    Resolver,
    builtin_method,
    plugin_resolver,
    resolve_methods,
)
from armvision.replay.output import (
    check_out,
    columns,
    csv_text,
    default_jobs,
    joints_figure,
    method_name_or_none,
    metrics,
    summary,
    targets_figure,
    write,
)
from armvision.replay.run import (
    Replay,
    Truth,
    replay,
)
from armvision.replay.settings import (
    COMPRESSED_SUFFIX,
    COMPRESSED_TYPE,
    COST_MS,
    IMAGE_SHAPE,
    IMAGE_TYPE,
    JOIN_TOLERANCE,
    LOOP_FIT,
    MEMORYLESS,
    MIN_SPAN_PAIRS,
    OVERLAP_PAIRS,
    PARALLEL_MIN_PAIRS,
    PRIORS,
    TRUE_BOX_TOPIC,
    TRUE_TARGET_TOPIC,
    WARM_UP_PAIRS,
    ReplaySettings,
)

__all__ = [
    "BUILTIN",
    "BagTopics",
    "COMPRESSED_SUFFIX",
    "COMPRESSED_TYPE",
    "COST_MS",
    "DEFAULT_METHODS",
    "IMAGE_SHAPE",
    "IMAGE_TYPE",
    "JOIN_TOLERANCE",
    "LOOP_FIT",
    "MEMORYLESS",
    "MIN_SPAN_PAIRS",
    "MethodSeries",
    "OVERLAP_PAIRS",
    "PARALLEL_MIN_PAIRS",
    "PREFETCH",
    "PRIORS",
    "Pair",
    "Pairer",
    "Replay",
    "ReplayMethod",
    "ReplaySettings",
    "Resolver",
    "Span",
    "TRUE_BOX_TOPIC",
    "TRUE_TARGET_TOPIC",
    "WARM_UP_PAIRS",
    "Truth",
    "bag_topics",
    "builtin_method",
    "check_out",
    "columns",
    "csv_text",
    "decode_image",
    "default_jobs",
    "joints_figure",
    "method_name_or_none",
    "metrics",
    "plugin_resolver",
    "read_pairs",
    "replay",
    "resolve_methods",
    "run_parallel",
    "summary",
    "targets_figure",
    "write",
]

"""The original ROS 1 interface (SPEC section 6) as data, and conversions without ROS.

Topic names, message rates, joint names and the command conventions of the coursework's
Gazebo world, plus armvision's own output topics. Nothing here imports rospy: images
cross as raw bytes (``tobytes`` / ``frombuffer``), which is all sensor_msgs/Image
holds, so no cv_bridge is needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from armvision import record

Array = np.ndarray

# -- the original world's topics (names shared with the bag writer, armvision.record) --

#: sensor_msgs/Image, bgr8, 800 x 800, at :data:`CAMERA_RATE`.
CAMERA_TOPICS = record.CAMERA_TOPICS
#: frame_id of each camera's images.
CAMERA_FRAMES = ("camera1", "camera2")
#: sensor_msgs/JointState of the true joints, at :data:`JOINT_STATE_RATE`.
JOINT_STATE_TOPIC = record.JOINT_STATES
#: Joint names of the original URDF, joint 1 to joint 4.
JOINT_NAMES = record.JOINT_NAMES
#: std_msgs/Float64 position commands of joints 1 to 4, rad.
JOINT_COMMAND_TOPICS = record.JOINT_COMMANDS
#: std_msgs/Float64 position commands of the target sphere's x, y, z, world frame, m.
TARGET_COMMAND_TOPICS = record.TARGET_COMMANDS
#: The same for the box (``x2``, ``y2``, ``z2``).
BOX_COMMAND_TOPICS = record.BOX_COMMANDS
#: The box's y command omits the visual offset B(t) includes: the box's centre is at
#: ``y2 - BOX_Y_COMMAND_OFFSET`` (world frame, m). SPEC section 6.
BOX_Y_COMMAND_OFFSET = record.BOX_Y_VISUAL_OFFSET

CAMERA_RATE = 30.0
JOINT_STATE_RATE = 50.0

# -- armvision's topics --------------------------------------------------------------------

#: sensor_msgs/JointState estimated from the two images (original joint names), stamped
#: with the images' stamp.
ESTIMATED_JOINT_STATE_TOPIC = record.ESTIMATED_JOINTS
#: geometry_msgs/PointStamped, base frame, m, stamped with the images' stamp.
TARGET_TOPIC = record.ESTIMATED_TARGET
BOX_TOPIC = record.ESTIMATED_BOX
#: geometry_msgs/PoseWithCovarianceStamped of the end effector by vision (base frame, m),
#: stamped with the images' stamp: the position block of its covariance is
#: ``ee_sigma_m**2 / 3`` per axis (``ee_sigma_m`` is the RMS length of the 3D error), or
#: :data:`UNKNOWN_VARIANCE` when the estimator gives no finite sigma; the orientation is
#: not estimated (identity, variance :data:`UNKNOWN_VARIANCE`).
EE_TOPIC = "/armvision/ee_estimated"
#: std_msgs/String, one JSON object per pair (:func:`armvision.ros.estimate.flags_record`):
#: the pair's stamps and whether each estimate should be trusted (``flagged``, ``flags``,
#: ``ee_sigma_m``, ``stale``, and the targets' own), since JointState and PointStamped
#: have no field for it.
ESTIMATE_FLAGS_TOPIC = "/armvision/estimate_flags"
#: Variance standing for "not known" in a covariance, m^2 or rad^2.
UNKNOWN_VARIANCE = 1e6
#: geometry_msgs/PointStamped of where the world really put the sphere and the box (base
#: frame), stamped like the images: ground truth for evaluation, as Gazebo's model states
#: were. Estimators never read these.
TRUE_TARGET_TOPIC = "/armvision/truth/target"
TRUE_BOX_TOPIC = "/armvision/truth/box"


def ee_covariance(ee_sigma_m: float | None) -> list[float]:
    """The 6 x 6 row-major covariance of :data:`EE_TOPIC`'s pose, m^2 and rad^2.

    Position: ``ee_sigma_m**2 / 3`` on each axis (isotropic, so its trace is
    ``ee_sigma_m**2``), or :data:`UNKNOWN_VARIANCE` for None, NaN or inf; orientation:
    :data:`UNKNOWN_VARIANCE` (not estimated).

    Examples
    --------
    >>> ee_covariance(0.03)[0], ee_covariance(0.03)[7], ee_covariance(None)[14]
    (0.0003, 0.0003, 1000000.0)
    """
    known = ee_sigma_m is not None and math.isfinite(ee_sigma_m)
    position = round(ee_sigma_m**2 / 3, 12) if known else UNKNOWN_VARIANCE  # type: ignore[operator]
    diagonal = [position] * 3 + [UNKNOWN_VARIANCE] * 3
    return [diagonal[i] if i == j else 0.0 for i in range(6) for j in range(6)]


#: frame_id of base-frame points (the world moved up 0.5 m to joint 1).
BASE_FRAME = "base"

#: The volume where the world accepts target and box positions, world frame, m: both
#: cameras see all of it. Commands outside are clipped to it.
TARGET_BOUNDS_WORLD = ((-8.0, 8.0), (-8.0, 8.0), (0.0, 14.0))

#: Receive buffer for image subscribers: rospy's default (64 KiB) costs latency on
#: 1.9 MB messages.
IMAGE_BUFF_SIZE = 2**24


# -- images --------------------------------------------------------------------------------

#: Encodings :func:`image_from_bytes` accepts, with their conversion to BGR.
_TO_BGR = {"bgr8": None, "rgb8": cv2.COLOR_RGB2BGR}


@dataclass(frozen=True)
class RawImage:
    """The fields of a sensor_msgs/Image that describe its pixels.

    Attributes
    ----------
    height, width : int
        px.
    step : int
        Bytes per row (``3 * width`` unless rows are padded).
    encoding : str
        ``"bgr8"`` (what the cameras publish) or ``"rgb8"``.
    data : bytes
    """

    height: int
    width: int
    step: int
    encoding: str
    data: bytes


def image_to_raw(image: Array) -> RawImage:
    """A BGR image as the fields of a ``bgr8`` sensor_msgs/Image.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8, BGR
    """
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) uint8 BGR image, got {image.dtype} {image.shape}")
    height, width = image.shape[:2]
    return RawImage(height, width, 3 * width, "bgr8", np.ascontiguousarray(image).tobytes())


def image_from_bytes(raw: RawImage, shape: tuple[int, int] = (800, 800)) -> Array:
    """The BGR image a sensor_msgs/Image holds, as ``(H, W, 3) uint8``.

    The array shares the message's bytes when it can (``bgr8`` without row padding).

    Raises
    ------
    ValueError
        An encoding other than bgr8 or rgb8, a size other than ``shape`` (H, W), or data
        shorter than ``height * step``: the message says which.
    """
    if raw.encoding not in _TO_BGR:
        raise ValueError(f"image encoding {raw.encoding!r} is not bgr8 or rgb8")
    if (raw.height, raw.width) != shape:
        raise ValueError(
            f"image is {raw.width} x {raw.height}, expected {shape[1]} x {shape[0]} "
            f"(the coursework cameras)"
        )
    if raw.step < 3 * raw.width or len(raw.data) < raw.height * raw.step:
        raise ValueError(
            f"image data has {len(raw.data)} bytes, step {raw.step}: too few for "
            f"{raw.width} x {raw.height} x 3"
        )
    rows = np.frombuffer(raw.data, np.uint8, count=raw.height * raw.step)
    image = rows.reshape(raw.height, raw.step)[:, : 3 * raw.width].reshape(raw.height, raw.width, 3)
    code = _TO_BGR[raw.encoding]
    return image if code is None else cv2.cvtColor(image, code)


# -- commands ------------------------------------------------------------------------------


def check_command(value: float, low: float, high: float, what: str) -> tuple[float | None, str]:
    """Validate one Float64 command: NaN and infinities are ignored, others clipped.

    Returns
    -------
    value : float or None
        The value to apply (clipped into ``[low, high]``), or None to ignore it.
    warning : str
        Empty when the command was fine as it came; otherwise what was done and why.

    Examples
    --------
    >>> check_command(2.0, -1.57, 1.57, "joint 2")
    (1.57, 'joint 2 command 2 is outside [-1.57, 1.57]: clipped to 1.57')
    >>> check_command(float("nan"), -1.0, 1.0, "joint 2")
    (None, 'joint 2 command nan is not a finite number: ignored')
    """
    value = float(value)
    if not math.isfinite(value):
        return None, f"{what} command {value:g} is not a finite number: ignored"
    clipped = min(max(value, low), high)
    if clipped != value:
        return (
            clipped,
            f"{what} command {value:g} is outside [{low:g}, {high:g}]: clipped to {clipped:g}",
        )
    return value, ""

"""A run as a Rerun recording (``.rrd``): the world in 3D, the cameras, the time series.

Everything is logged on one ``sim_time`` timeline (the world's seconds), in the base
frame, and written to the file as the run goes: the images at once, the rest a second
at a time (one ``send_columns`` chunk per entity, far cheaper than a message per entity
and frame). No viewer is needed; open the file with ``rerun FILE.rrd``. Every entity
has one row per frame (an empty row where an estimate is missing, so the viewer shows
nothing rather than a stale one); the images one per ``image_every`` frames. Paths:

====================================  ====================================================
``base``                              the base frame (z up), the white base cylinder
``base/arm/{true,estimated}/links``   J1, J2, J4, EE as one line strip
``base/arm/{true,estimated}/spheres`` the four marker spheres, their radii and colours
                                      (estimated: wireframe)
``base/target/{true,estimated}``      the orange sphere (estimated: wireframe; cleared
``base/box/{true,estimated}``         when lost) and the box
``base/goal``                         where the controller sends the end effector (3.2)
``base/clearance``                    the shortest gap between the arm and the box (4.2)
``base/camera{1,2}``                  ``Transform3D`` + ``Pinhole`` (static, real poses)
``base/camera{1,2}/image``            the camera image, JPEG (every ``image_every``-th)
``base/camera{1,2}/overlay/...``      what the estimator found, projected (skeleton,
                                      sphere circles, target circle, box outline)
``series/joints/{true,estimated}``    q1..q4 (four series each), rad
``series/joints/command``             the controller's joint commands (the follower node)
``series/ee_to_sphere/...``           true and estimated distance, the reach bound, m
``series/clearance/{true,estimated}`` m (4.2)
``series/residual_px/{joints,...}``   the fits' RMS residuals, px
``series/flags/...``                  0/1: joints held, target and box seen per camera,
                                      target tracked
====================================  ====================================================

The Rerun SDK is an optional extra (``pip install 'armvision[rerun]'``), pinned to
:data:`RERUN_VERSION` because the ``.rrd`` format changes between releases; it is
imported only here, when a recording starts (:func:`require_rerun`).

The parts: :mod:`~armvision.rerun_log.recording` (the SDK pin, the options' checks, the
streamed and atomic writing of the file, reading one back), :mod:`~armvision.rerun_log.scene`
(the static scene and the styles), :mod:`~armvision.rerun_log.logger` (the frames drawn:
:class:`RerunLogger`).
"""

from armvision.rerun_log.logger import RerunLogger
from armvision.rerun_log.recording import (
    INSTALL_HINT,
    RERUN_VERSION,
    TIMELINE,
    RecordingFile,
    check_recording,
    check_rrd_path,
    read_column,
    require_rerun,
    rows_per_entity,
)
from armvision.rerun_log.scene import pinhole_matrix

__all__ = [
    "INSTALL_HINT",
    "RERUN_VERSION",
    "TIMELINE",
    "RecordingFile",
    "RerunLogger",
    "check_recording",
    "check_rrd_path",
    "pinhole_matrix",
    "read_column",
    "require_rerun",
    "rows_per_entity",
]

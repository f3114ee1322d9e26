"""Your own method in the benchmark: plug-in joint estimators, target detectors, controllers.

A plug-in is a *factory*, a callable taking no arguments, named ``package.module:factory``
(or ``path/to/file.py:factory``), or listed under the ``armvision.methods`` entry-point
group of an installed package so that its name alone finds it. What the factory returns
decides what it is:

==============  ============================================================  ==========
kind            the object has                                                tasks
==============  ============================================================  ==========
``joints``      ``estimate(image1, image2, prev=None)`` returning the four    2.1, 4.1
                joint angles (any sequence of 4 floats, rad) or a             (4.3)
                :class:`~armvision.vision.estimates.JointEstimate`
``targets``     ``kind = "targets"`` and ``estimate(image1, image2,           2.2
                prev=None)`` returning a
                :class:`~armvision.vision.estimates.TargetEstimate`, the
                sphere's centre (3 floats, m, base frame), a pair
                ``(sphere, box)`` of such (either None where not found), or
                None (nothing found)
``controller``  ``step(q, ee, target, box=None)`` returning the joint         3.2, 4.2
                command (4 floats, rad, or a
                :class:`~armvision.control.servo.Command`)
==============  ============================================================  ==========

Images are BGR ``uint8`` ``(800, 800, 3)`` arrays, camera 1 first (copies: a plug-in may
change them); ``prev`` is what the method returned last (None at the start; after a
frame it failed on, what it returned before). A controller gets, every frame at 30 Hz,
the estimated joint angles ``q`` (4,), rad, end effector ``ee`` (3,), target centre
``target`` (3,) or None when not found, and box centre ``box`` (3,) or None, in m in the
base frame, from armvision's estimators, or from the joint estimator (and target
detector) named with the same NAME. An object may say which arms it handles,
``variants = ("colour", "black")`` (default colour only): with black it also runs on 4.3.

One NAME may be given several factories of different kinds (``--method mine=m:joints
--method mine=m:control``): they are one method, and its controller is fed by its own
joint estimator. :func:`methods_from_args` turns the command line's ``--method`` values
into :class:`Method` objects; :func:`joint_estimator`, :func:`target_detector` and
:func:`controller` resolve a method name (``ours``, ``seed`` or a plug-in) to an object
the tasks and ``replay`` can run.

Plug-ins run guarded (:class:`Guard`): a call that raises, answers NaN or the wrong shape,
or takes longer than the timeout is a :class:`PluginFailure` for that frame, never an
error of the run; the tasks count such frames per kind (:class:`FailureLog`).

The package: :mod:`~armvision.plugins.protocols` (the kinds, what each must have, the
failures), :mod:`~armvision.plugins.loading` (factories found, imported and checked),
:mod:`~armvision.plugins.guard` (calls on a thread of their own, with a timeout, answers
checked; the failure log), :mod:`~armvision.plugins.resolve` (a method name to an
object that runs). Everything is importable from ``armvision.plugins`` itself.
"""

# The names of __all__, then (``X as X``) the others importable from here as they were
# before the package was split; armvision's tasks and tests import some of them.
from armvision.plugins.guard import (
    FailureLog,
    Guard,
    PluginController,
    PluginJoints,
    PluginTargets,
)
from armvision.plugins.guard import plugin_about as plugin_about
from armvision.plugins.loading import ENTRY_POINT_GROUP, Method, Part, methods_from_args
from armvision.plugins.loading import RESERVED as RESERVED
from armvision.plugins.loading import check_name as check_name
from armvision.plugins.loading import entry_point as entry_point
from armvision.plugins.loading import installed as installed
from armvision.plugins.loading import load_factory as load_factory
from armvision.plugins.loading import method_of as method_of
from armvision.plugins.loading import part_of as part_of
from armvision.plugins.protocols import DEFAULT_TIMEOUT_S, FAILURES, Controller, PluginFailure
from armvision.plugins.protocols import KINDS as KINDS
from armvision.plugins.protocols import TASKS_OF_KIND as TASKS_OF_KIND
from armvision.plugins.protocols import classify as classify
from armvision.plugins.resolve import controller, joint_estimator, target_detector

__all__ = [
    "DEFAULT_TIMEOUT_S",
    "ENTRY_POINT_GROUP",
    "FAILURES",
    "Controller",
    "FailureLog",
    "Guard",
    "Method",
    "Part",
    "PluginController",
    "PluginFailure",
    "PluginJoints",
    "PluginTargets",
    "controller",
    "joint_estimator",
    "methods_from_args",
    "target_detector",
]

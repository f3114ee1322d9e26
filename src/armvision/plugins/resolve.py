"""Method names to objects the tasks and ``replay`` run: ``ours``, ``seed`` or a plug-in.

A plug-in's joint estimator, target detector or controller is a fresh instance, guarded
(:mod:`armvision.plugins.guard`); a built-in name goes to :mod:`armvision.vision.methods`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from armvision.io import InputError
from armvision.plugins.guard import PluginController, PluginJoints, PluginTargets
from armvision.plugins.loading import Method
from armvision.plugins.protocols import DEFAULT_TIMEOUT_S
from armvision.robot import Variant
from armvision.vision.estimates import JointsFromImages


def _find(name: str, methods: Sequence[Method]) -> Method | None:
    return next((m for m in methods if m.name == name), None)


def joint_estimator(
    name: str,
    variant: Variant = "colour",
    *,
    methods: Sequence[Method] = (),
    fixed_q1: float | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
) -> JointsFromImages:
    """The joint estimator of method ``name``: ``ours``, ``seed`` or a plug-in in ``methods``.

    A plug-in's is a fresh instance, guarded (:class:`PluginJoints`: a failed frame
    raises :class:`PluginFailure`, a ``NoAnswer``); ``fixed_q1`` applies to the
    built-in methods only.

    Raises
    ------
    InputError
        An unknown name, a plug-in without a joint estimator or not for ``variant``.
    """
    found = _find(name, methods)
    if found is None:
        from armvision.vision.methods import joint_estimator as built_in  # imported on use

        try:
            return built_in(name, variant, fixed_q1=fixed_q1)
        except ValueError as error:
            raise InputError(f"{error} (or a plug-in's NAME)") from None
    part = found.joints
    if part is None:
        raise InputError(f"method {name} has no joint estimator (it is {', '.join(found.about())})")
    if variant not in part.variants:
        raise InputError(
            f"method {name}'s joint estimator handles the {', '.join(part.variants)} arm only"
        )
    return PluginJoints(part.make(), variant, timeout_s)


def target_detector(
    name: str, *, methods: Sequence[Method] = (), timeout_s: float = DEFAULT_TIMEOUT_S
) -> Any:
    """The target detector of method ``name`` (see :func:`joint_estimator`)."""
    found = _find(name, methods)
    if found is None:
        from armvision.vision.methods import target_detector as built_in  # imported on use

        try:
            return built_in(name)
        except ValueError as error:
            raise InputError(f"{error} (or a plug-in's NAME)") from None
    if found.targets is None:
        raise InputError(f"method {name} has no target detector (it is {', '.join(found.about())})")
    return PluginTargets(found.targets.make(), timeout_s)


def controller(
    name: str, *, methods: Sequence[Method] = (), timeout_s: float = DEFAULT_TIMEOUT_S
) -> PluginController:
    """The controller of plug-in method ``name``, guarded."""
    found = _find(name, methods)
    if found is None or found.controller is None:
        raise InputError(f"method {name} has no plug-in controller")
    return PluginController(found.controller.make(), timeout_s)

"""Purpose-built plug-ins for the tests (loaded by path: ``tests/_plugins.py:NAME``)."""

import time

import numpy as np

from armvision.tasks.loop_state import ours_controller
from armvision.vision.black import BlackJointEstimator
from armvision.vision.targets import TargetDetector


class Flaky:
    """Good, raises, NaN, 3 floats, a string, good, ... (frame by frame, in turn)."""

    def __init__(self):
        self.calls = 0
        self.prevs = []

    def estimate(self, image1, image2, prev=None):
        self.prevs.append(prev)
        self.calls += 1
        image1[:] = 0  # its own copy: must not change anyone else's figures
        k = (self.calls - 1) % 5
        if k == 1:
            raise ValueError("boom")
        if k == 2:
            return [0.0, np.nan, 0.0, 0.0]
        if k == 3:
            return [0.0, 0.0, 0.0]
        if k == 4:
            return "abc"
        return [0.0, 0.0, 0.0, float(self.calls)]


class Sleeper:
    """Sleeps far longer than any test's --method-timeout."""

    def estimate(self, image1, image2, prev=None):
        time.sleep(120.0)
        return [0.0, 0.0, 0.0, 0.0]


class RaisingController:
    def step(self, q, ee, target, box=None):
        raise RuntimeError("no control today")


class OursTargets:
    """armvision's own target detector, declared as one."""

    kind = "targets"

    def __init__(self):
        self.detector = TargetDetector()

    def estimate(self, image1, image2, prev=None):
        return self.detector.estimate(image1, image2, prev)


def ours_follower():
    return ours_controller(False, 1.0 / 30.0)


def ours_avoider():
    return ours_controller(True, 1.0 / 30.0)


def ours_black():
    """armvision's black-arm estimator (q1 held at 0, as 4.3 runs it), declared for it."""
    estimator = BlackJointEstimator(fixed_q1=0.0)
    estimator.variants = ("black",)
    return estimator


def nothing():
    return object()


def broken_factory():
    raise OSError("the model file is missing")


class Both:
    def estimate(self, image1, image2, prev=None):
        return [0.0] * 4

    def step(self, q, ee, target, box=None):
        return q


NOT_CALLABLE = 3

"""Soft colour edges: blur, JPEG and pixelation labelled at the half level (vision/segment.py),
and a blurred frame's outlines placed on their ramps (vision/soft_edges.py).

Fixed-seed corruptions of one rendered pose. Without the half-level labels (the sharp
thresholds alone) this pose's end effector is 60 mm off under defocus blur of severity 3
and the target sphere is lost under severity 1, and the blurred spheres' areas shrink
beyond the bounds below; the severity-1 blur bounds held before too (10 and 26 mm then,
21 and 17 mm now: a regression guard, not a fix's proof).
"""

import cv2
import numpy as np
import pytest

from armvision import corruptions
from armvision.sim import World
from armvision.vision.joints import JointEstimator
from armvision.vision.joints_observations import SOFT_OUTLINE_POINTS
from armvision.vision.segment import SPHERE_COLOUR, Colour, ColourFrame
from armvision.vision.soft_edges import (
    SOFT_EDGES,
    Streak,
    _half_level,
    ramps,
    refine_outline,
    streak,
)
from armvision.vision.targets import TargetDetector

Q = [0.4, 0.6, -0.5, 0.7]


@pytest.fixture(scope="module")
def colour():
    with World("colour", targets=True) as w:
        w.set_time(7.0)
        w.set_q(Q)
        yield w.render(), w.truth()


def corrupted(images, family, severity, seed=0):
    return tuple(
        corruptions.corrupt(im, family, severity, np.random.default_rng([seed, c]))
        for c, im in enumerate(images)
    )


def _ee_error(est, truth):
    return float(np.linalg.norm(est.ee_base - truth.joints_base[3]))


def test_a_clean_render_is_not_soft(colour):
    for image in colour[0]:
        assert not ColourFrame(image).soft


@pytest.mark.parametrize("family, severity", [("defocus_blur", 1), ("defocus_blur", 3)])
def test_blurred_spheres_keep_their_area(colour, family, severity):
    image = colour[0][0]
    clean = ColourFrame(image)
    soft = ColourFrame(corrupted((image,), family, severity)[0])
    assert soft.soft
    for name in ("blue", "green", "red"):
        a = clean.outline(SPHERE_COLOUR[name]).area
        b = soft.outline(SPHERE_COLOUR[name]).area
        assert 0.75 * a <= b <= 1.35 * a, (name, a, b)


@pytest.mark.parametrize(
    "family, severity, bound_m",
    [("defocus_blur", 1, 0.03), ("defocus_blur", 3, 0.04), ("motion_blur", 1, 0.03)],
)
def test_colour_joints_survive_blur(colour, family, severity, bound_m):
    images, truth = colour
    est = JointEstimator().estimate(*corrupted(images, family, severity))
    assert _ee_error(est, truth) <= bound_m


@pytest.mark.parametrize("family, severity", [("pixelate", 3), ("jpeg", 3), ("defocus_blur", 5)])
def test_colour_joints_survive_or_flag(colour, family, severity):
    images, truth = colour
    est = JointEstimator().estimate(*corrupted(images, family, severity))
    assert _ee_error(est, truth) <= 0.03 or est.flagged


def test_targets_survive_defocus(colour):
    images, truth = colour
    est = TargetDetector().estimate(*corrupted(images, "defocus_blur", 1))
    assert est.target_base is not None
    assert np.linalg.norm(est.target_base - truth.target_base) <= 0.03


@pytest.mark.parametrize("family, severity", [("motion_blur", 1), ("motion_blur", 3)])
def test_motion_blur_is_never_silent(colour, family, severity):
    # A one-sided streak shifts the targets by about 100 mm (measured): flagged as soft.
    images, _ = colour
    frames = corrupted(images, family, severity)
    joints = JointEstimator().estimate(*frames)
    targets = TargetDetector().estimate(*frames)
    assert "soft" in joints.flags
    assert targets.target_flagged and targets.box_flagged


# -- outlines placed on their ramps (vision/soft_edges.py) ---------------------------------

YELLOW_BGR = (0, 216, 216)


def _disc_image(centre, radius, bar=None, scale=8):
    """A grey frame with a yellow disc (exact pixel coverage) and an optional black bar."""
    big = np.full((800 * scale, 800 * scale, 3), 178, np.uint8)
    c = tuple(int(round((x + 0.5) * scale)) for x in centre)
    cv2.circle(big, c, int(round(radius * scale)), YELLOW_BGR, -1)
    if bar is not None:
        (u0, v0), (u1, v1) = bar
        cv2.rectangle(big, (u0 * scale, v0 * scale), (u1 * scale, v1 * scale), (8, 8, 8), -1)
    return cv2.resize(big, (800, 800), interpolation=cv2.INTER_AREA)


@pytest.mark.parametrize("severity", [2, 3])
def test_crossings_lie_on_a_blurred_discs_outline(severity):
    # A disc beside a black bar (a link), defocused: the labelled boundary pixels lie
    # 0.3-1 px off the outline beside the bar (its black reads as the disc's dark), the
    # crossings that are kept within 0.15 px on average.
    centre, radius = np.array([400.3, 380.6]), 15.2
    image = _disc_image(centre, radius, bar=((414, 330), (424, 381)))
    frame = ColourFrame(corruptions.defocus_blur(image, severity, np.random.default_rng(0)))
    assert frame.soft and SOFT_EDGES.refines(frame)
    outline = frame.outlines({Colour.YELLOW: None})[Colour.YELLOW]
    refined = refine_outline(frame, outline)
    inset = SOFT_EDGES.curvature * frame.edge_sigma**2 / radius

    def error(points):
        return np.linalg.norm(points - centre, axis=1) - (radius - inset)

    kept = error(refined.points[refined.silhouette])
    assert len(kept) >= 40
    assert abs(kept.mean()) <= 0.15 and np.sqrt(np.mean(kept**2)) <= 0.3
    labelled = error(outline.points[outline.silhouette])
    assert np.sqrt(np.mean(labelled**2)) >= 2 * np.sqrt(np.mean(kept**2))


def test_which_frames_are_refined(colour):
    # A crisp render never; JPEG's soft chroma yes; a blur wider than the small spheres
    # (defocus severity 5, edge_sigma about 6 px) no.
    images, _ = colour
    assert not SOFT_EDGES.refines(ColourFrame(images[0]))
    jpeg = ColourFrame(corrupted(images[:1], "jpeg", 1)[0])
    assert jpeg.soft and SOFT_EDGES.refines(jpeg)
    wide = ColourFrame(corrupted(images[:1], "defocus_blur", 5)[0])
    assert wide.soft and not SOFT_EDGES.refines(wide)


def test_a_motion_streak_is_told_from_a_defocus(colour):
    # Severity 3, both cameras: a one-sided streak's ramps are as wide as its share along
    # each normal (streak about 0.4), a disk's the same every way (under 0.1).
    images, _ = colour
    views = JointEstimator()._views
    for family, streaked in (("motion_blur", True), ("defocus_blur", False)):
        for image in corrupted(images, family, 3):
            frame = ColourFrame(image)
            assert SOFT_EDGES.wide_blur(frame), family
            found = [o for o in views.outlines(frame).values() if o is not None]
            value = ramps(frame, found).streak
            assert (value > 0.2) if streaked else (value < 0.1), (family, value)
            assert views.streaked(frame) == streaked


@pytest.mark.parametrize("radius", [8.0, 16.0])
def test_a_streaked_discs_crossings_are_modelled(radius):
    # ImageNet-C's severity-3 kernel (half-Gaussian taps, sigma 8) along -u on a dark
    # disc: read as a wide blur's outlines are, the crossings lie up to 0.8 px inside
    # the shifted disc where the normal is across the streak; the model within 0.1 px.
    half, ss = 70, 4
    fine = (np.arange((2 * half + 1) * ss) + 0.5) / ss - half - 0.5
    inside = fine[None, :] ** 2 + fine[:, None] ** 2 < radius**2
    disc = np.where(inside, 0.0, 178.0).reshape(2 * half + 1, ss, -1, ss).mean(axis=(1, 3))
    blurred = cv2.filter2D(disc.astype(np.float32), -1, corruptions.motion_kernel(15, 8.0, 0.0))
    a = np.linspace(-np.pi, np.pi, 24, endpoint=False)
    u = np.column_stack([np.cos(a), np.sin(a)])
    model, _ = Streak(np.array([-1.0, 0.0]), 8.0).crossing_shift(u, radius, 2.7)
    centre = np.array([half, half]) + np.array([-5.1, 0.0])  # the straight edges' shift
    moved, ok = _half_level(blurred, np.zeros(2), 2.7, True, centre + radius * u, u, SOFT_EDGES)
    seen = np.einsum("ij,ij->i", moved - centre, u) - radius
    assert ok.all()
    assert seen.min() < -0.35  # the effect is there
    assert np.abs(seen - model).max() < 0.1, np.round(np.c_[seen, model], 2)


def test_a_streak_is_read_off_the_ramps(colour):
    # Severity 3, both cameras: the direction the content is streaked along (the kernel's
    # angle from the seeded stream, the content moving back along it) within 15 degrees,
    # and the taps' sigma (8 px) within 2 px.
    images, _ = colour
    views = JointEstimator()._views
    for c, image in enumerate(corrupted(images, "motion_blur", 3)):
        angle = np.deg2rad(np.random.default_rng([0, c]).uniform(-45.0, 45.0))
        frame = ColourFrame(image)
        assert views.streaked(frame)
        raw = frame.outlines(SOFT_OUTLINE_POINTS).values()
        found = streak(frame, [refine_outline(frame, o) for o in raw if o is not None])
        assert found is not None
        truth = -np.array([np.cos(angle), np.sin(angle)])
        assert found.direction @ truth > np.cos(np.deg2rad(15.0)), (found, truth)
        assert 6.0 <= found.sigma_px <= 10.0, found

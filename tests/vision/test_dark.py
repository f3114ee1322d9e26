import cv2
import numpy as np
import pytest

from armvision.io import InputError
from armvision.vision.dark import BACKGROUND, DARK, UNKNOWN, DarkFrame

SKY, GROUND = 178, 86


def synthetic():
    """Sky over ground, a black ring (outer radius 40, hole 15) and a dim orange disc."""
    image = np.full((800, 800, 3), SKY, np.uint8)
    image[400:] = GROUND
    cv2.circle(image, (300, 420), 40, (8, 8, 8), -1)
    cv2.circle(image, (300, 420), 15, (GROUND,) * 3, -1)
    cv2.circle(image, (355, 420), 16, (0, 5, 10), -1)  # a target's unlit side: dim, not grey
    return image


def test_classes():
    frame = DarkFrame(synthetic())
    classes = frame.classes_at(np.array([[300, 390], [300, 420], [355, 420], [100, 100], [-3, 5]]))
    assert classes.tolist() == [DARK, BACKGROUND, UNKNOWN, BACKGROUND, UNKNOWN]


def test_outline_and_hole_with_outward_normals():
    frame = DarkFrame(synthetic())
    sil = frame.silhouette(max_points=400)
    r = np.linalg.norm(sil.points - [300, 420], axis=1)
    outer, hole = r > 30, r < 25
    assert outer.any() and hole.any()
    radial = (sil.points - [300, 420]) / r[:, None]
    # Outward: away from the centre on the outline, toward it in the hole.
    assert np.all(np.einsum("ij,ij->i", sil.normals[outer], radial[outer]) > 0.7)
    assert np.all(np.einsum("ij,ij->i", sil.normals[hole], radial[hole]) < -0.7)
    assert sil.silhouette[hole].all()
    # Where the orange disc touches the ring, the boundary is not the arm's outline.
    touching = outer & (sil.points[:, 0] > 335) & (np.abs(sil.points[:, 1] - 420) < 8)
    assert touching.any() and not sil.silhouette[touching].any()
    assert sil.silhouette[outer & (sil.points[:, 0] < 290)].all()


def test_marked_pixels_are_unknown():
    image = synthetic()
    unknown = np.zeros((800, 800), np.uint8)
    unknown[380:460, 260:300] = 255
    frame = DarkFrame(image, unknown=unknown)
    assert frame.classes_at(np.array([[270, 420], [320, 420]])).tolist() == [UNKNOWN, DARK]


def test_distance_to_dark():
    frame = DarkFrame(synthetic())
    d = frame.lookup_distance(np.array([[300.0, 390.0], [300.0, 350.0], [700.0, 100.0]]), 12.0)
    np.testing.assert_allclose(d, [0.0, 12.0, 12.0])
    d = frame.lookup_distance(np.array([[300.0, 375.0]]), 12.0)
    assert 3.0 < d[0] < 7.0  # 5 px above the ring's top


def test_an_image_dark_everywhere_is_refused():
    with pytest.raises(InputError, match="dark over"):
        DarkFrame(np.zeros((800, 800, 3), np.uint8))

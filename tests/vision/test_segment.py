import cv2
import numpy as np
import pytest

from armvision.io import InputError
from armvision.vision.segment import THRESHOLDS, Colour, ColourFrame

SKY = (178, 178, 178)
PURE = {
    Colour.RED: (0, 0, 255),
    Colour.ORANGE: (9, 102, 201),
    Colour.YELLOW: (0, 255, 255),
    Colour.GREEN: (0, 255, 0),
    Colour.BLUE: (255, 0, 0),
}


def canvas():
    return np.full((800, 800, 3), SKY, np.uint8)


@pytest.mark.parametrize("colour", list(PURE))
@pytest.mark.parametrize("light", [0.06, 0.3, 0.6, 1.0])
def test_hue_classes_hold_under_any_light(colour, light):
    bgr = np.array([[np.round(np.array(PURE[colour]) * light)]], np.uint8)
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV_FULL)[0, 0]
    assert hsv[1] >= THRESHOLDS.min_saturation
    assert THRESHOLDS.hue_table()[hsv[0]] == colour


def test_greys_and_black_are_unlabelled():
    image = canvas()
    image[100:200, 100:200] = (6, 6, 6)  # a black link
    image[300:400, 300:400] = (255, 255, 255)  # the white base
    frame = ColourFrame(image)
    assert frame.labels.size == 0
    assert all(frame.outline(c) is None for c in PURE)


def test_outline_marks_where_a_link_hides_the_disc():
    image = canvas()
    cv2.circle(image, (400, 300), 20, PURE[Colour.BLUE], -1)
    image[290:310, 395:460] = (5, 5, 5)  # a black link across the right half
    frame = ColourFrame(image)
    outline = frame.outline(Colour.BLUE, max_points=None)
    assert outline is not None
    distance = np.linalg.norm(outline.points - [400, 300], axis=1)
    # Silhouette points sit on the circle; points beside the link are flagged.
    assert np.all(np.abs(distance[outline.silhouette] - 19.5) < 1.0)
    # Boundary points along the link edge, away from where it meets the rim.
    x, y = outline.points.T
    beside_link = (x > 397) & (x < 412) & (np.abs(y - 299.5) < 12)
    assert beside_link.any() and not outline.silhouette[beside_link].any()
    assert outline.silhouette.mean() > 0.5


def test_outline_at_the_image_edge_is_not_silhouette():
    image = canvas()
    cv2.circle(image, (795, 300), 15, PURE[Colour.GREEN], -1)
    outline = ColourFrame(image).outline(Colour.GREEN, max_points=None)
    assert outline is not None
    on_edge = outline.points[:, 0] >= 799
    assert on_edge.any() and not outline.silhouette[on_edge].any()


def test_two_blobs_of_one_colour_are_silhouette_all_round():
    # The sphere and the box are both orange: the normals of each blob point out of that
    # blob, so the sides facing each other are silhouette too.
    image = canvas()
    cv2.circle(image, (300, 300), 11, PURE[Colour.ORANGE], -1)
    image[290:311, 330:341] = PURE[Colour.ORANGE]
    outline = ColourFrame(image).outline(Colour.ORANGE, max_points=None)
    assert outline is not None and outline.silhouette.all()


def test_two_pieces_of_one_sphere_form_one_outline():
    image = canvas()
    cv2.circle(image, (300, 300), 20, PURE[Colour.RED], -1)
    image[296:305, 270:331] = (4, 4, 4)  # a link cuts it in two
    outline = ColourFrame(image).outline(Colour.RED, max_points=None)
    assert outline is not None
    assert abs(outline.centroid[1] - 300) < 1.0 and abs(outline.centroid[0] - 300) < 1.0


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((800, 800), np.uint8), "3 colour channels"),
        (np.zeros((800, 800, 4), np.uint8), "3 colour channels"),
        (np.zeros((600, 800, 3), np.uint8), "800 x 800"),
        (np.zeros((800, 800, 3), np.float32), "uint8"),
        ([[0, 0, 0]], "numpy array"),
    ],
)
def test_bad_images_are_refused(bad, message):
    with pytest.raises(InputError, match=message):
        ColourFrame(bad)

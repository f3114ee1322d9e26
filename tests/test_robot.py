import numpy as np
import pytest

from armvision.robot import JOINTS, SPHERES, make_arm


def test_both_variants_follow_spec_section_1():
    colour, black = make_arm("colour"), make_arm("black")
    assert [s.name for s in colour.spheres] == list(SPHERES)
    assert [(s.radius, s.offset) for s in colour.spheres] == [
        (0.7, 0.35),
        (0.6, 0.3),
        (0.4, 0.2),
        (0.3, 0.15),
    ]
    assert [(s.radius, s.offset) for s in black.spheres] == [
        (0.5, 0.25),
        (0.5, 0.25),
        (0.3, 0.15),
        (0.3, 0.15),
    ]
    assert all(max(s.rgba[:3]) == 0 for s in black.spheres)
    assert [JOINTS[s.anchor] for s in colour.spheres] == ["j1", "j2", "j4", "ee"]
    assert [s.frame for s in colour.spheres] == [0, 2, 4, 4]
    assert colour.link_lengths == (2.5, 3.5, 3.0)
    np.testing.assert_allclose(colour.upper, [np.pi, np.pi / 2, np.pi / 2, np.pi / 2])
    np.testing.assert_allclose(colour.lower, -np.array(colour.upper))


def test_arm_is_frozen_and_holds_no_state():
    arm = make_arm()
    with pytest.raises(AttributeError):
        arm.variant = "black"  # type: ignore[misc]
    assert not hasattr(arm, "q")


def test_unknown_variant_is_refused():
    with pytest.raises(ValueError, match="unknown arm variant"):
        make_arm("blue")  # type: ignore[arg-type]


def test_limits_and_clip():
    arm = make_arm()
    q = np.array([[4.0, 0.0, 0.0, 0.0], [0.0, 1.0, -1.0, 1.5]])
    np.testing.assert_array_equal(arm.within_limits(q), [False, True])
    np.testing.assert_allclose(arm.clip([4.0, 2.0, -2.0, 0.1]), [np.pi, np.pi / 2, -np.pi / 2, 0.1])

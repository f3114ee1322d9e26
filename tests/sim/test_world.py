import cv2
import numpy as np
import pytest

from armvision import camera, kinematics
from armvision.robot import BASE_IN_WORLD, make_arm
from armvision.sim import World
from armvision.sim.light import ambient_level
from armvision.target_paths import box_path_base, sphere_path_base


@pytest.fixture(scope="module")
def world():
    with World() as w:
        yield w


@pytest.mark.parametrize("variant", ["colour", "black"])
def test_mujoco_poses_agree_with_kinematics_at_200_random_q(variant, rng):
    arm = make_arm(variant)
    with World(variant) as w:
        for q in rng.uniform(arm.lower, arm.upper, size=(200, 4)):
            w.set_q(q)
            truth = w.truth()
            np.testing.assert_allclose(
                truth.joints_base, kinematics.joint_positions(arm, q), atol=1e-9
            )
            np.testing.assert_allclose(
                truth.spheres_base, kinematics.sphere_centres(arm, q), atol=1e-9
            )
            np.testing.assert_allclose(truth.joints_base[3], kinematics.fk_dh(arm, q), atol=1e-9)


def test_images_are_bgr_uint8_800_square(world):
    world.set_q([0.0, 0.0, 0.0, 0.0])
    images = world.render()
    assert len(images) == 2
    for image in images:
        assert image.shape == (800, 800, 3) and image.dtype == np.uint8
    # BGR: the red sphere (EE, straight up at q = 0) is bright in channel 2 only.
    uv = camera.project(camera.CAMERA1, world.truth().spheres_base[3] + BASE_IN_WORLD)
    b, g, r = images[0][int(round(uv[1])), int(round(uv[0]))]
    assert r > 50 and b < 10 and g < 10


def test_commands_are_clipped_and_slew_limited(world):
    world.set_q([0.0, 0.0, 0.0, 0.0])
    applied = world.set_joint_command([4.0, 2.0, -0.2, 1.0])
    np.testing.assert_allclose(applied, [np.pi, np.pi / 2, -0.2, 1.0])
    world.step(0.1)
    np.testing.assert_allclose(world.q, [0.5, 0.5, -0.2, 0.5])  # 5 rad/s for 0.1 s
    for _ in range(30):
        world.step(0.05)
    np.testing.assert_allclose(world.q, applied)
    with pytest.raises(ValueError, match="finite"):
        world.set_joint_command([np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="4 values"):
        world.set_joint_command([0, 0, 0])


def test_placing_the_arm_outside_its_limits_is_refused(world):
    with pytest.raises(ValueError, match="outside the joint limits"):
        world.set_q([0.0, 1.6, 0.0, 0.0])


def test_targets_follow_their_paths_and_commands():
    with World() as w:
        for _ in range(45):
            w.step()
        truth = w.truth()
        np.testing.assert_allclose(truth.t, 1.5)
        np.testing.assert_allclose(truth.target_base, sphere_path_base(1.5), atol=1e-9)
        np.testing.assert_allclose(truth.box_base, box_path_base(1.5), atol=1e-9)
        start = truth.target_base
        goal = start + np.array([3.0, 0.0, 0.0])
        w.set_target_command(goal)
        w.step(0.2)
        np.testing.assert_allclose(w.truth().target_base, start + [1.0, 0, 0], atol=1e-9)
        w.step(1.0)
        np.testing.assert_allclose(w.truth().target_base, goal, atol=1e-9)
        w.place_targets(box_base=np.array([1.0, 2.0, 7.0]))
        np.testing.assert_allclose(w.truth().box_base, [1.0, 2.0, 7.0])
        w.follow_paths()
        np.testing.assert_allclose(w.truth().box_base, box_path_base(w.t), atol=1e-9)


def orange_mask(image):
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    return cv2.inRange(hsv, (8, 150, 30), (20, 255, 255))


def test_no_targets_hides_them():
    with World(targets=False) as w:
        w.set_time(3.0)
        assert w.truth().target_base is None and w.truth().box_base is None
        assert all(orange_mask(img).sum() == 0 for img in w.render())
    with World(targets=True) as w:
        w.set_time(3.0)
        assert all(orange_mask(img).sum() > 0 for img in w.render())


def test_light_sweep_changes_colours_not_the_sky():
    levels, yellow = [], []
    with World(targets=False) as w:
        w.set_q([0.0, 0.5, 0.5, 0.5])
        yellow_px = camera.project(camera.CAMERA1, w.truth().spheres_base[0] + BASE_IN_WORLD)
        u, v = np.round(yellow_px).astype(int)
        for t in [0.0, 10.0, 20.0, 30.0]:
            w.set_time(t)
            image = w.render_camera(0)
            levels.append(w.light_level)
            yellow.append(int(image[v, u, 1]))
            assert tuple(image[5, 5]) == (178, 178, 178)
            assert tuple(image[5, 795]) == (178, 178, 178)
    np.testing.assert_allclose(levels, ambient_level(np.array([0, 300, 600, 900])))
    assert yellow[2] > yellow[1] > yellow[0] and yellow[3] == yellow[1]
    with World(targets=False, light_sweep=False) as w:
        w.set_time(0.0)
        first = w.render_camera(0)
        w.set_time(10.0)
        assert np.array_equal(first, w.render_camera(0))


def test_rendering_is_deterministic(world):
    world.set_q([0.2, -0.3, 0.4, -0.5])
    world.set_time(4.0)
    a = world.render()
    b = world.render()
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def marker_grid(sign):
    a = np.array([-6, -4.5, -3, -1.5, 1.5, 3, 4.5, 6.0])
    z = np.array([1, 2.5, 4, 5.5, 7, 8.5, 10.0])
    aa, zz = np.meshgrid(a, z)
    return np.column_stack([aa.ravel(), sign * aa.ravel(), zz.ravel()])


@pytest.mark.parametrize("sign", [1, -1])
def test_rendered_markers_sit_where_the_camera_model_projects_them(sign):
    markers = marker_grid(sign)
    radius = 0.15
    with World(targets=False, markers_world=markers) as w:
        w.set_q([0.0, 0.0, 0.0, 0.0])
        images = w.render()
    for cam, image in zip(camera.CAMERAS, images, strict=True):
        mask = cv2.inRange(image, (200, 0, 200), (255, 60, 255))
        n, _, stats, centroids = cv2.connectedComponentsWithStats(mask)
        found = centroids[1:]
        assert n - 1 == len(markers), f"{cam.name}: {n - 1} blobs for {len(markers)} markers"
        expected, _ = camera.project_sphere(cam, markers, radius)
        distance = np.linalg.norm(found[:, None] - expected[None], axis=2)
        nearest = distance.min(axis=0)
        assert len(set(distance.argmin(axis=0))) == len(markers)
        print(f"{cam.name}: median {np.median(nearest):.3f} px, worst {nearest.max():.3f} px")
        assert nearest.max() < 0.5, f"{cam.name}: worst marker {nearest.max():.2f} px off"


@pytest.mark.slow
def test_sphere_colours_and_apparent_radii_match_spec():
    # Observed in the original (SPEC section 4), BGR: yellow (0, 154..216, 154..216),
    # blue (201, 4, 4), green (3, 181, 3), red (3, 3, 154); radii from the pinhole model.
    with World(targets=False) as w:
        w.set_q([0.0, 0.6, -0.9, -0.9])  # every sphere fully visible in camera 1
        ids = [w.model.geom(f"sphere_{n}").id for n in ("yellow", "blue", "green", "red")]
        medians = {}
        for t in (0.0, 20.0):  # light 0.1 and 0.7
            w.set_time(t)
            image = w.render_camera(0)
            seg = w.render_camera(0, segmentation=True)
            medians[t] = [np.median(image[seg == i], axis=0) for i in ids]
            for i, centre in zip(ids, w.truth().spheres_base, strict=True):
                points = np.argwhere(seg == i)[:, ::-1].astype(np.float32)
                _, r_found = cv2.minEnclosingCircle(points)
                radius = w.model.geom_size[i, 0]
                _, r_model = camera.project_sphere(camera.CAMERA1, centre + BASE_IN_WORLD, radius)
                assert abs(r_found + 0.5 - r_model) / r_model < 0.15
    yellow_low, yellow_high = medians[0.0][0], medians[20.0][0]
    np.testing.assert_allclose(yellow_low, [0, 154, 154], atol=20)
    np.testing.assert_allclose(yellow_high, [0, 216, 216], atol=20)
    mid = {
        t: np.mean([medians[0.0][k], medians[20.0][k]], axis=0)
        for k, t in [(1, "blue"), (2, "green"), (3, "red")]
    }
    np.testing.assert_allclose(mid["blue"], [201, 4, 4], atol=45)
    np.testing.assert_allclose(mid["green"], [3, 181, 3], atol=45)
    np.testing.assert_allclose(mid["red"], [3, 3, 154], atol=45)


@pytest.mark.slow
def test_ground_sky_and_black_variant_look_like_the_original():
    with World("black", targets=False) as w:
        w.set_q([0.0, 0.6, -0.9, -0.9])
        for t in (0.0, 20.0):
            w.set_time(t)
            image = w.render_camera(0)
            seg = w.render_camera(0, segmentation=True)
            ground = image[seg == w.model.geom("ground").id]
            assert 55 <= np.median(ground) <= 155
            assert tuple(image[5, 400]) == (178, 178, 178)
            for name in ("sphere_yellow", "sphere_blue", "link3", "link4"):
                pixels = image[seg == w.model.geom(name).id]
                assert pixels.size and np.median(pixels) < 40, name
                assert pixels.max() > 0  # never the exact black that the sky replaces

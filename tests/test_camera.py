import numpy as np

from armvision import camera as c


def world_points(rng, n):
    return np.column_stack([rng.uniform(-6, 6, n), rng.uniform(-6, 6, n), rng.uniform(0, 12, n)])


def test_spec_projection_equations(rng):
    p = world_points(rng, 200)
    X, Y, Z = p.T
    f = 400 / np.tan(np.radians(40))
    assert abs(c.CAMERA1.f - f) < 1e-6 and abs(f - 476.7) < 0.01
    np.testing.assert_allclose(
        c.project(c.CAMERA1, p),
        np.column_stack([399.5 + f * Y / (18 - X), 399.5 - f * (Z - 6) / (18 - X)]),
        atol=1e-9,
    )
    np.testing.assert_allclose(
        c.project(c.CAMERA2, p),
        np.column_stack([399.5 + f * X / (Y + 18), 399.5 - f * (Z - 6) / (Y + 18)]),
        atol=1e-9,
    )


def test_triangulating_exact_projections_recovers_the_point(rng):
    p = world_points(rng, 500)
    uv = [c.project(cam, p) for cam in c.CAMERAS]
    result = c.triangulate(c.CAMERAS, tuple(uv))
    np.testing.assert_allclose(result.p_world, p, atol=1e-6)
    assert np.all(result.residual_px < 1e-6)


def test_triangulation_reports_reprojection_error(rng):
    p = world_points(rng, 50)
    uv1 = c.project(c.CAMERA1, p)
    uv2 = c.project(c.CAMERA2, p) + np.array([0.0, 4.0])  # inconsistent rows
    result = c.triangulate(c.CAMERAS, (uv1, uv2))
    assert np.all(result.residual_px > 0.5)
    np.testing.assert_allclose(
        result.residual_px, c.reprojection_error(c.CAMERAS, (uv1, uv2), result.p_world)
    )


def test_back_projected_rays_pass_through_the_point(rng):
    p = world_points(rng, 100)
    for cam in c.CAMERAS:
        origin, direction = c.back_project(cam, c.project(cam, p))
        to_point = p - origin
        np.testing.assert_allclose(
            np.linalg.norm(np.cross(direction, to_point), axis=1), 0, atol=1e-9
        )
        assert np.all(np.sum(direction * to_point, axis=1) > 0)


def test_points_behind_a_camera_project_to_nan():
    assert np.all(np.isnan(c.project(c.CAMERA1, np.array([20.0, 0.0, 6.0]))))


def test_sphere_image_centre_and_radius_match_a_sampled_outline(rng):
    # Sample the sphere's outline directly: rays tangent to the sphere, projected.
    for _ in range(20):
        centre = world_points(rng, 1)[0]
        r = rng.uniform(0.2, 0.8)
        cam = c.CAMERA1 if rng.random() < 0.5 else c.CAMERA2
        uv, radius = c.project_sphere(cam, centre, r)
        pc = c.to_camera(cam, centre)
        d = np.linalg.norm(pc)
        axis = pc / d
        a = np.cross(axis, [1.0, 0, 0])
        a /= np.linalg.norm(a)
        b = np.cross(axis, a)
        half = np.arcsin(r / d)
        phi = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
        rays = np.cos(half) * axis + np.sin(half) * (
            np.outer(np.cos(phi), a) + np.outer(np.sin(phi), b)
        )
        outline = np.column_stack(
            [cam.cx + cam.f * rays[:, 0] / rays[:, 2], cam.cy + cam.f * rays[:, 1] / rays[:, 2]]
        )
        x, y = outline.T
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cross = x * yn - xn * y
        signed_area = cross.sum() / 2
        centroid = [
            np.sum((x + xn) * cross) / (6 * signed_area),
            np.sum((y + yn) * cross) / (6 * signed_area),
        ]
        area = abs(signed_area)
        np.testing.assert_allclose(uv, centroid, atol=1e-3)
        np.testing.assert_allclose(radius, np.sqrt(area / np.pi), rtol=1e-4)


def test_spec_apparent_radii_at_18_m():
    # SPEC section 2: yellow 18.5 px, blue 15.9, green 10.6, red 7.9, target 10.6.
    for r, expected in [(0.7, 18.5), (0.6, 15.9), (0.4, 10.6), (0.3, 7.9)]:
        _, radius = c.project_sphere(c.CAMERA1, np.array([0.0, 0.0, 6.0]), r)
        assert abs(radius - expected) < 0.1


def test_shifted_camera_moves_pixels():
    p = np.array([1.0, 2.0, 3.0])
    shifted = c.CAMERA1.shifted(dv=3.0)
    np.testing.assert_allclose(c.project(shifted, p) - c.project(c.CAMERA1, p), [0, 3.0])

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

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


# -- stacked projection ------------------------------------------------------------------


def tilted_camera(rng):
    """A camera with a general rotation and principal point, looking at the origin."""
    centre = rng.uniform([10, -12, 2], [16, 12, 9])
    forward = -centre / np.linalg.norm(centre)
    right = np.cross(forward, rng.normal(size=3))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    R = tuple(tuple(float(v) for v in row) for row in (right, down, forward))
    return c.Camera("tilted", 640, 480, 520.0, 300.2, 251.7, tuple(centre), R)


def stack_and_cameras(rng):
    cams = (c.CAMERA1, c.CAMERA2, tilted_camera(rng))
    return c.CameraStack.of(cams), cams


def test_stacked_projection_is_each_cameras_projection(rng):
    stack, cams = stack_and_cameras(rng)
    p = world_points(rng, 60).reshape(3, 20, 3)  # any leading shape
    uv, duv = stack.project_points(p)
    assert uv.shape == (3, 3, 20, 2) and duv.shape == (3, 3, 20, 2, 3)
    for i, cam in enumerate(cams):
        np.testing.assert_allclose(uv[i], c.project(cam, p), atol=1e-9)
        np.testing.assert_array_equal(stack.to_camera(p)[i], c.to_camera(cam, p))
        np.testing.assert_allclose(stack.to_camera(p)[i, ..., 2], c.depth(cam, p), atol=1e-12)
    assert len(stack) == 3
    assert not stack.R.flags.writeable


def central_difference(f, p, h=1e-6):
    """d f / d p by central differences: f maps (N, 3) to (C, N, ...); out (C, N, ..., 3)."""
    cols = [(f(p + h * e) - f(p - h * e)) / (2 * h) for e in np.eye(3)]
    return np.stack(cols, axis=-1)


def test_projection_jacobian_matches_central_differences(rng):
    stack, _ = stack_and_cameras(rng)
    p = world_points(rng, 300)
    _, duv = stack.project_points(p)
    numeric = central_difference(lambda x: stack.project_points(x)[0], p)
    scale = stack.f[:, None] / stack.to_camera(p)[..., 2]  # f / z, px/m
    error = np.abs(duv - numeric).max(axis=(-1, -2)) / scale
    assert error.max() < 1e-6


def test_sphere_images_and_their_approximate_jacobian(rng):
    stack, cams = stack_and_cameras(rng)
    p = world_points(rng, 300)
    for r in (0.2, 0.5, 1.0):
        uv, rho, duv, drho = stack.sphere_images(p, r)
        for i, cam in enumerate(cams):
            uv_i, rho_i = c.project_sphere(cam, p, r)
            np.testing.assert_allclose(uv[i], uv_i, atol=1e-9)
            np.testing.assert_allclose(rho[i], rho_i, atol=1e-9)
        x = stack.to_camera(p)
        z = x[..., 2]
        t = np.hypot(x[..., 0], x[..., 1]) / z  # tangent of the angle off the axis
        f_z = stack.f[:, None] / z
        num_uv = central_difference(lambda x, r=r: stack.sphere_images(x, r)[0], p)
        num_rho = central_difference(lambda x, r=r: stack.sphere_images(x, r)[1], p)
        # The bounds the docstring gives for the approximation (measured: up to 0.99 of
        # them over 2000 points and four cameras), with 10 % to spare.
        uv_error = np.abs(duv - num_uv).max(axis=(-1, -2))
        assert np.all(uv_error <= 1.1 * 1.5 * (1 + t**2) * (r / z) ** 2 * f_z)
        rho_error = np.abs(drho - num_rho).max(axis=-1)
        assert np.all(rho_error <= 1.1 * (t / 2 + 2 * (r / z) ** 2) * rho / z)
        assert rho_error.max() > 0.01 * (rho / z).max()  # it is an approximation


def test_on_the_optical_axis_the_radius_derivative_is_nearly_exact():
    # The off-axis growth of the ellipse, all drho_dp leaves out, vanishes on the axis.
    for i, cam in enumerate(c.CAMERAS):
        p = cam.C + np.outer([8.0, 14.0, 20.0], cam.R[2])  # along the optical axis
        stack = c.CameraStack.of(c.CAMERAS)
        _, rho, _, drho = stack.sphere_images(p, 0.5)
        num = central_difference(lambda x, stack=stack: stack.sphere_images(x, 0.5)[1], p)
        z = stack.to_camera(p)[i, :, 2]
        error = np.abs(drho[i] - num[i]).max(axis=-1)
        assert np.all(error <= 2 * (0.5 / z) ** 2 * rho[i] / z)


in_front = st.tuples(
    st.floats(-6, 6, allow_nan=False), st.floats(-6, 6, allow_nan=False), st.floats(0, 12)
)


@given(p=in_front)
def test_project_then_triangulate_round_trip(p):
    p = np.array(p)
    uv = tuple(c.project(cam, p) for cam in c.CAMERAS)
    result = c.triangulate(c.CAMERAS, uv)
    np.testing.assert_allclose(result.p_world, p, atol=1e-6)
    assert result.residual_px < 1e-6


@given(
    u=st.floats(0, 799),
    v=st.floats(0, 799),
    s=st.floats(1.0, 40.0),
    camera=st.sampled_from(c.CAMERAS),
)
def test_back_project_then_project_round_trip(u, v, s, camera):
    origin, direction = c.back_project(camera, np.array([u, v]))
    np.testing.assert_allclose(c.project(camera, origin + s * direction), [u, v], atol=1e-7)
    uv, _ = c.CameraStack.of((camera,)).project_points(origin + s * direction)
    np.testing.assert_allclose(uv[0], [u, v], atol=1e-7)


def test_sphere_image_radius_is_where_the_rays_leave_the_sphere():
    # The outline's reach from the ellipse's centre, against rays marched to the sphere.
    from armvision.camera import sphere_image, sphere_image_radius

    f, c, r = 476.7, np.array([3.0, 2.0, 18.0]), 0.5
    uv, rho = sphere_image(f, 399.5, 399.5, c, r)
    angle = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    directions = np.stack([np.cos(angle), np.sin(angle)], axis=-1)

    def hits(p):
        m = np.array([(p[0] - 399.5) / f, (p[1] - 399.5) / f, 1.0])
        m /= np.linalg.norm(m)
        return np.linalg.norm(c - (c @ m) * m) < r

    marched = []
    for u in directions:
        lo, hi = 0.0, 50.0
        for _ in range(50):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if hits(uv + mid * u) else (lo, mid)
        marched.append(lo)
    reach = sphere_image_radius(f, c, r, directions)
    np.testing.assert_allclose(reach, marched, atol=1e-6)
    assert reach.min() < rho < reach.max()  # an ellipse, stretched away from the axis
    # Partly behind the camera: no ellipse.
    assert np.isnan(sphere_image_radius(f, np.array([1.0, 0.0, 0.2]), r, directions[:1]))[0]

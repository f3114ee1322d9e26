"""The robustness benchmark: scoring rules, time faults, and a tiny run of the task."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from armvision import corruptions
from armvision.tasks import robustness as R
from armvision.tasks.robustness import cells as RC
from armvision.tasks.robustness import task as RT
from armvision.tasks.runner import TASKS, parse_tasks, run


def truth(q=(0.0, 0.2, -0.3, 0.4), ee=(0.0, 0.0, 8.0)):
    return SimpleNamespace(
        q=np.array(q),
        joints_base=np.array([[0, 0, 0], [0, 0, 2.5], [0, 0, 6], ee], float),
        target_base=np.array([1.0, 0.0, 6.0]),
        box_base=np.array([2.0, 2.0, 7.0]),
    )


def joint_estimate(ee, q=(0.0, 0.2, -0.3, 0.4), **extra):
    return SimpleNamespace(ee_base=np.array(ee, float), q=np.array(q), **extra)


def test_silent_failures_use_the_floor_the_sigma_and_the_flag():
    t = truth()
    joints = (1, 2, 3, 4)
    outcomes = [
        R.score_joints(joint_estimate((0, 0, 8.01)), t, joints, False),  # 1 cm: fine
        R.score_joints(joint_estimate((0, 0, 8.2)), t, joints, False),  # silent
        R.score_joints(joint_estimate((0, 0, 8.2), flagged=True), t, joints, False),
        R.score_joints(joint_estimate((0, 0, 8.2), ee_sigma_m=0.1), t, joints, False),
        R.score_joints(joint_estimate((0, 0, 8.4), ee_sigma_m=0.1), t, joints, False),  # silent
        R.score_joints(None, t, joints, False),  # refused: flagged, not scored
    ]
    cell = R.joint_cell(outcomes, joints)
    assert cell["silent_failures"] == 2
    assert cell["fraction_flagged"] == pytest.approx(2 / 6)
    assert cell["lost"] == 1 and cell["crashes"] == 0
    assert cell["ee_median_m"] == pytest.approx(0.2)
    assert cell["joint_rmse_rad"] == pytest.approx(0.0)
    assert set(cell) | {"family", "severity", "estimator", "method", "mode"} == set(R.CELL_KEYS)


def test_the_unflagged_estimates_have_their_own_median():
    t = truth()
    joints = (1, 2, 3, 4)
    outcomes = [
        R.score_joints(joint_estimate((0, 0, 8.01)), t, joints, False),  # 1 cm, unflagged
        R.score_joints(joint_estimate((0, 0, 8.03)), t, joints, False),  # 3 cm, unflagged
        R.score_joints(joint_estimate((0, 0, 9.0), flagged=True), t, joints, False),
        R.score_joints(joint_estimate((0, 0, 9.0), flagged=True), t, joints, False),
        R.score_joints(None, t, joints, False),  # refused: flagged
    ]
    cell = R.joint_cell(outcomes, joints)
    assert cell["ee_median_m"] == pytest.approx(0.515)
    assert cell["ee_unflagged_median_m"] == pytest.approx(0.02)
    assert cell["ee_unflagged_p95_m"] == pytest.approx(0.029)
    flagged = [R.score_joints(joint_estimate((0, 0, 9.0), flagged=True), t, joints, False)]
    assert R.joint_cell(flagged, joints)["ee_unflagged_median_m"] is None


def test_the_largest_joint_error_is_over_every_estimate_and_scored_joint():
    t = truth()
    outcomes = [
        R.score_joints(joint_estimate((0, 0, 8.0), q=(0.9, 0.21, -0.3, 0.4)), t, (2, 3, 4), False),
        R.score_joints(
            joint_estimate((0, 0, 8.0), q=(0.0, 0.2, -0.33, 0.4), flagged=True), t, (2, 3, 4), False
        ),
        R.score_joints(None, t, (2, 3, 4), False),
    ]
    # q1's 0.9 rad is not scored here; the flagged estimate's 0.03 rad on q3 is.
    assert R.joint_cell(outcomes, (2, 3, 4))["joint_max_rad"] == pytest.approx(0.03)


def test_joint_identity_counts_twins():
    t = truth(q=(0.3, 0.5, -0.4, 0.6))
    twin_q = (0.3 - np.pi, -0.5, 0.4, -0.6)
    cell = R.joint_cell(
        [
            R.score_joints(joint_estimate((0, 0, 8), q=t.q), t, (1, 2, 3, 4), False),
            R.score_joints(joint_estimate((0, 0, 8), q=twin_q), t, (1, 2, 3, 4), False),
        ],
        (1, 2, 3, 4),
    )
    assert cell["identity"] == pytest.approx(0.5)
    assert cell["silent_failures"] == 0  # same EE: a twin is no EE error


def test_target_scores_floor_flags_and_identity():
    t = truth()
    seen = np.ones((2, 2))
    good = SimpleNamespace(target_base=t.target_base + 0.01, box_base=t.box_base)
    swapped = SimpleNamespace(target_base=t.box_base, box_base=t.target_base)
    flagged = SimpleNamespace(target_base=t.box_base, box_base=t.target_base, target_flagged=True)
    lost = SimpleNamespace(target_base=None, box_base=t.box_base)
    cell = R.target_cell(
        [
            R.score_targets(good, t, seen, False),
            R.score_targets(swapped, t, seen, False),
            R.score_targets(flagged, t, seen, False),  # the box still fails silently
            R.score_targets(lost, t, np.zeros((2, 2)), False),
        ]
    )
    assert cell["silent_failures"] == 2
    assert cell["identity"] == pytest.approx(1 / 3)  # the last frame is not scored
    assert cell["lost"] == 1
    assert cell["fraction_flagged"] == pytest.approx(2 / 4)
    assert cell["sphere_median_m"] == pytest.approx(np.linalg.norm(t.box_base - t.target_base))


def test_coverage_counts_unflagged_estimates_within_two_sigma():
    t = truth()
    joints = (1, 2, 3, 4)
    outcomes = [
        # errors 0.01, 0.03, 0.05 and 0.2 m, sigma 0.02 m: the first two within 2 sigma
        R.score_joints(joint_estimate((0, 0, 8.01), ee_sigma_m=0.02), t, joints, False),
        R.score_joints(joint_estimate((0, 0, 8.03), ee_sigma_m=0.02), t, joints, False),
        R.score_joints(joint_estimate((0, 0, 8.05), ee_sigma_m=0.02), t, joints, False),
        R.score_joints(
            joint_estimate((0, 0, 8.2), ee_sigma_m=0.02, flagged=True), t, joints, False
        ),
        R.score_joints(None, t, joints, False),  # refused: not counted
    ]
    cell = R.joint_cell(outcomes, joints)
    assert cell["ee_unflagged"] == 3 and cell["ee_within_2sigma"] == 2
    assert cell["ee_coverage_2sigma"] == pytest.approx(2 / 3)
    assert cell["ee_sigma_over_error"] == pytest.approx(0.02 / 0.03)
    assert cell["sphere_coverage_2sigma"] is None and cell["box_unflagged"] is None
    # An estimator that states no sigma (the seed's) has no coverage, not 0 %.
    seed = R.joint_cell([R.score_joints(joint_estimate((0, 0, 8.01)), t, joints, False)], joints)
    assert seed["ee_unflagged"] is None and seed["ee_coverage_2sigma"] is None


def test_target_coverage_is_per_object_and_pools_over_cells():
    t = truth()
    seen = np.ones((2, 2))

    def est(d_sphere, d_box, **extra):
        return SimpleNamespace(
            target_base=t.target_base + [d_sphere, 0, 0],
            box_base=t.box_base + [0, d_box, 0],
            target_sigma_m=0.01,
            box_sigma_m=0.04,
            **extra,
        )

    outcomes = [
        R.score_targets(est(0.005, 0.1), t, seen, False),  # sphere in, box out
        R.score_targets(est(0.03, 0.05), t, seen, False),  # sphere out, box in
        R.score_targets(est(0.5, 0.01, target_flagged=True), t, seen, False),  # box only
    ]
    cell = R.target_cell(outcomes)
    assert (cell["sphere_unflagged"], cell["sphere_within_2sigma"]) == (2, 1)
    assert (cell["box_unflagged"], cell["box_within_2sigma"]) == (3, 2)
    assert cell["box_sigma_over_error"] == pytest.approx(0.04 / 0.05)
    assert cell["ee_coverage_2sigma"] is None
    # Pooled over cells, per family and overall: counts add, medians are of the pool.
    clock = RC._Clock({}, {}, {})
    subject = next(s for s in R.subjects() if (s.estimator, s.method) == ("targets", "ours"))
    RC._collect(clock, "jpeg", subject, outcomes)
    RC._collect(clock, "blur", subject, outcomes[:1])
    seed = next(s for s in R.subjects() if (s.estimator, s.method) == ("targets", "seed"))
    RC._collect(clock, "jpeg", seed, outcomes)  # only ours are pooled
    every = R.score_targets(est(0.5, 0.5, target_flagged=True, box_flagged=True), t, seen, False)
    RC._collect(clock, "lag", subject, [every])
    summary = R.uncertainty(clock.sigma, ["clean", "jpeg", "blur", "lag"])
    assert summary["families"]["lag"]["box"]["unflagged"] == 0
    assert summary["families"]["clean"] == {}
    assert summary["families"]["jpeg"]["box"]["unflagged"] == 3
    overall = summary["overall"]
    assert set(overall) == {"target_sphere", "box"}
    assert (overall["target_sphere"]["unflagged"], overall["target_sphere"]["within_2sigma"]) == (
        3,
        2,
    )
    assert overall["box"]["median_error_m"] == pytest.approx(0.075)  # of 0.1, 0.05, 0.01, 0.1
    assert overall["box"]["sigma_over_error"] == pytest.approx(0.04 / 0.075)
    table = R.uncertainty_table(summary)
    assert "| **overall** |" in table and "66.7 %" in table
    assert "| lag |  |  | none unflagged | none unflagged |" in table
    assert "target sphere 66.7 % within 2 sigma" in R.uncertainty_line(summary)


def test_time_faults_deliver_the_documented_frames():
    assert [R.camera2_source("lag", 3, i) for i in range(6)] == [0, 0, 0, 0, 1, 2]
    period = R.FAULT_PERIOD
    repeat = [R.camera2_source("repeat", 2, i) for i in range(period + 7)]
    start = R.FAULT_START
    assert repeat[start : start + 2] == [start - 1, start - 1]
    assert repeat[start + 2] == start + 2
    assert repeat[period + start + 1] == period + start - 1
    blank = [R.camera2_source("blank", 5, i) for i in range(period)]
    assert blank.count(None) == 5 and blank[start - 1] == start - 1
    with pytest.raises(ValueError):
        R.camera2_source("fog", 1, 5)


def test_streams_are_reproducible_and_independent():
    a = R.stream(0, "jpeg", 3, 1, "colour", 0).random(4)
    np.testing.assert_array_equal(a, R.stream(0, "jpeg", 3, 1, "colour", 0).random(4))
    for other in (R.stream(0, "jpeg", 3, 1, "colour", 1), R.stream(1, "jpeg", 3, 1, "colour", 0)):
        assert not np.array_equal(a, other.random(4))


def test_robustness_runs_by_name_only():
    assert "robustness" in TASKS
    assert parse_tasks("robustness") == ["robustness"]
    assert "robustness" not in parse_tasks("all")


def test_the_subjects_are_the_method_maps_estimators():
    # Published as the seed team's code runs (q1 held at 0); armvision's colour arm with q1
    # free, its black arm with q1 = 0; each built fresh.
    from armvision.vision.baseline.black import SeedBlackEstimator
    from armvision.vision.baseline.joints import SeedJointEstimator
    from armvision.vision.baseline.targets import SeedTargetDetector
    from armvision.vision.black import BlackJointEstimator
    from armvision.vision.joints import JointEstimator
    from armvision.vision.targets import TargetDetector

    built = {(s.estimator, s.method): s.make() for s in R.subjects()}
    kinds = {key: type(e) for key, e in built.items()}
    assert kinds == {
        ("colour_joints", "ours"): JointEstimator,
        ("colour_joints", "seed"): SeedJointEstimator,
        ("targets", "ours"): TargetDetector,
        ("targets", "seed"): SeedTargetDetector,
        ("black_arm", "ours"): BlackJointEstimator,
        ("black_arm", "seed"): SeedBlackEstimator,
    }
    assert built["colour_joints", "ours"].fixed_q1 is None
    assert built["black_arm", "ours"].fixed_q1 == 0.0 == built["colour_joints", "seed"].fixed_q1
    again = [s.make() for s in R.subjects()]
    assert all(a is not b for a, b in zip(built.values(), again, strict=True))


@pytest.mark.slow
def test_occluders_hide_the_targets_they_cover_and_other_families_none():
    """The targets' visible fractions under occluders follow the pixels they paint over."""
    frames = R.render_poses(np.array([[0.3, 0.4, -0.3, 0.5]]), np.array([2.0]))
    frame = frames[0]
    assert np.allclose(frame.visible, frame.target_seen.mean(axis=-1))
    assert R.visible_under(frame, "jpeg", 3, 0, 0) is frame.visible
    checked = 0
    for seed in range(40):
        under = R.visible_under(frame, "occluders_grey", 5, seed, 0)
        assert np.all(under <= frame.visible + 1e-12)
        for c in range(2):
            image = frame.images["colour"][c]
            painted = R.stream(seed, "occluders_grey", 5, 0, "colour", c)
            out = corruptions.corrupt(image, "occluders_grey", 5, painted)
            change = np.abs(out.astype(int) - image).max(axis=2)
            full = np.abs(np.array(corruptions.SKY_GREY) - image.astype(int)).max(axis=2)
            changed = change >= 0.5 * np.maximum(full, 1)  # at least half painted
            for o in range(2):
                seen = frame.target_seen[o, c]
                px = np.rint(frame.target_pixels[o, c][seen]).astype(int)
                if not len(px):
                    continue
                share = np.mean(changed[px[:, 1], px[:, 0]])  # seen points painted over
                left = under[o, c] / frame.visible[o, c]
                assert abs((1 - left) - share) <= 0.1
                checked += share > 0.2
    assert checked >= 3  # some seeds did cover a target


@pytest.mark.slow
def test_a_tiny_benchmark_writes_every_cell_with_every_key(tmp_path):
    options = {
        "robustness_poses": 2,
        "robustness_frames": 8,
        "robustness_families": ["jpeg", "occluders_black", "lag", "blank"],
        "robustness_jobs": 1,
    }
    run(["robustness"], tmp_path / "out", options=options, stream=None)
    folder = tmp_path / "out" / "robustness"
    names = {p.name for p in folder.iterdir()}
    assert {"metrics.json", "relative_error.md", "severities_1_3_5.md", "examples.png"} <= names
    assert {f"errors_{e}.png" for e in R.ESTIMATORS} <= names
    metrics = json.loads((folder / "metrics.json").read_text())
    cells = metrics["cells"]
    # clean + 2 families x 5 severities, clean trajectory + 2 faults x 5; 6 subjects each.
    assert len(cells) == (1 + 10 + 1 + 10) * 6
    for cell in cells:
        assert list(cell) == list(R.CELL_KEYS)
    keyed = {(c["family"], c["severity"], c["estimator"], c["method"]): c for c in cells}
    clean = keyed[("clean", 0, "colour_joints", "ours")]
    assert clean["frames"] == 2 and clean["ee_median_m"] < 0.02 and clean["silent_failures"] == 0
    assert keyed[("clean", 0, "targets", "ours")]["sphere_median_m"] < 0.03
    lag = keyed[("lag", 5, "black_arm", "seed")]
    assert lag["frames"] == 8 and lag["mode"] == "sequence" and lag["joints"] == "q2,q3,q4"
    blank = keyed[("blank", 5, "colour_joints", "ours")]
    assert blank["fraction_flagged"] is not None
    report = (tmp_path / "out" / "report.md").read_text()
    assert "Robustness" in report and "| family |" in report
    assert "'family'" not in report  # the cells are shown as tables, not dumped


class _Clocked:
    """A stand-in estimator that records the stamps it is handed."""

    def __init__(self, seen):
        self.seen = seen

    def estimate(self, image1, image2, prev=None, *, stamps=None):
        self.seen.append((int(image1[0, 0, 0]), int(image2[0, 0, 0]), stamps))


def _frames(n):
    from types import SimpleNamespace

    return [
        R.Frame(
            {"colour": (np.full((4, 4, 3), i, np.uint8), np.full((4, 4, 3), 100 + i, np.uint8))},
            {"colour": SimpleNamespace(t=(i + 1) / 30)},
            np.ones((2, 2)),
        )
        for i in range(n)
    ]


@pytest.mark.parametrize("family, k", [("lag", 3), ("repeat", 2), ("blank", 2)])
def test_time_faults_hand_each_camera_its_own_stamp(family, k):
    """As a ROS system delivers them: the stamp of the frame each image shows."""
    seen = []
    subject = R.Subject("colour_joints", "ours", "colour", lambda: _Clocked(seen))
    frames = _frames(12)
    R.sequence_outcomes(frames, family, k, subject)
    for i, (first, second, stamps) in enumerate(seen):
        source = R.camera2_source(family, k, i)
        assert first == i and stamps[0] == pytest.approx((i + 1) / 30)
        if source is None:  # blank: nothing from the camera but the current time
            assert second == 0 and stamps[1] == stamps[0]
        else:
            assert second == 100 + source and stamps[1] == pytest.approx((source + 1) / 30)
    seen.clear()
    R.sequence_outcomes(frames, family, k, subject, stamps=False)
    assert all(stamps is None for *_, stamps in seen)


@pytest.mark.parametrize("family, k", [("lag", 2), ("repeat", 3), ("blank", 1)])
def test_camera2_fault_in_a_loop_delivers_what_camera2_source_says(family, k):
    fault = R.Camera2Fault(family, k)
    for i, frame in enumerate(_frames(25)):
        images, stamps = fault(i, frame.images["colour"], (i / 30, i / 30))
        source = R.camera2_source(family, k, i)
        assert images[0] is frame.images["colour"][0] and stamps[0] == i / 30
        if source is None:
            assert not images[1].any() and stamps[1] == i / 30
        else:
            assert images[1][0, 0, 0] == 100 + source and stamps[1] == source / 30
    with pytest.raises(ValueError):
        R.Camera2Fault("fog", 1)


def test_camera_pose_moves_only_camera2_as_each_severity_says():
    from armvision.camera import CAMERAS
    from armvision.tasks import camera_pose
    from armvision.vision.calibration import rotation_angle

    for severity, move in enumerate(camera_pose.MOVES, start=1):
        one, two = camera_pose.moved_cameras(severity)
        assert one == CAMERAS[0]
        np.testing.assert_allclose(two.C - CAMERAS[1].C, move.shift_m, atol=1e-12)
        assert np.degrees(rotation_angle(two.R, CAMERAS[1].R)) == pytest.approx(move.roll_deg)
        assert two.f == pytest.approx(CAMERAS[1].f * (1 + move.focal))
        # A turn about the optical axis leaves the axis where it was.
        np.testing.assert_allclose(two.R[2], CAMERAS[1].R[2], atol=1e-12)
    assert "camera_pose" in R.FAMILIES


@pytest.mark.slow
def test_camera_pose_family_flags_nominal_and_is_accurate_calibrated():
    cells, found = R.camera_pose_cells(0, 2)
    assert len(cells) == 2 * 5
    for cell in cells:
        assert list(cell) == list(R.CELL_KEYS)
        assert cell["family"] == "camera_pose" and cell["frames"] == 2
        assert cell["silent_failures"] == 0
        if cell["mode"] == "nominal_assumed":
            assert cell["fraction_flagged"] == 1.0
        else:
            assert cell["mode"] == "calibrated"
            assert cell["ee_median_m"] < 0.012 and cell["fraction_flagged"] == 0.0
    for record in found.values():
        assert record["error_after"]["focal"] < 0.005
        assert record["residual_px_after"] < record["residual_px_before"]


def test_the_description_takes_its_numbers_from_the_settings(monkeypatch):
    from armvision import corruptions
    from armvision.tasks import camera_pose

    about = RT._about(20, 90)
    assert all(move.label in about for move in camera_pose.MOVES)
    assert "by 0.6 down to 0.1" in about
    monkeypatch.setattr(corruptions, "DIM_LIGHT", (0.7, 0.2))
    assert "by 0.7 down to 0.2" in RT._about(20, 90)


def test_image_family_cells_runs_the_subjects_and_severities_asked():
    """The quick bench's loop (benchmarks/bench_robustness.py): a chosen few subjects and
    severities, each subject's time on the clock, camera 1 kept per severity."""
    seen = []

    class Answers:
        def estimate(self, image1, image2, prev=None):
            seen.append(image1.mean())
            return joint_estimate((0.0, 0.0, 8.01), flagged=False, ee_sigma_m=0.01)

    image = np.full((16, 16, 3), 100, np.uint8)
    frames = [
        R.Frame(
            {w: (image, image) for w in ("colour", "black")},
            {w: truth() for w in ("colour", "black")},
            np.ones((2, 2)),
        )
        for _ in range(3)
    ]
    people = [RC.Subject("colour_joints", "ours", "colour", Answers)]
    clock, examples = RC._Clock({}, {}, {}), {}
    cells = R.image_family_cells(
        frames, "brightness", 0, clock, examples, people=people, severities=(2, 4)
    )
    assert [(c["severity"], c["estimator"], c["method"]) for c in cells] == [
        (2, "colour_joints", "ours"),
        (4, "colour_joints", "ours"),
    ]
    assert all(c["frames"] == 3 and abs(c["ee_median_m"] - 0.01) < 1e-9 for c in cells)
    assert clock.calls == {"colour_joints/ours": 6} and len(seen) == 6
    assert len(examples["brightness"]) == 2
    assert examples["brightness"][0].mean() != image.mean()  # corrupted, not the clean image

import re

from armvision.report.labels import format_number, format_value, label, unit_of
from armvision.report.page import html_page, markdown
from armvision.report.tables import (
    TaskPage,
    comparison_rows,
    grids,
    lead_table,
    other_rows,
    results_table,
    run_table,
)

METRICS = {
    "ours": {"q2": {"rmse": 0.0031, "max": 0.028}, "extra": 1.5},
    "seed": {"q2": {"rmse": 1.02, "max": 3.14}},
    "frames": 1800,
    "light_sweep": True,
    "twin_flips": {"ours": 0, "seed": 4},
    "hidden_frames": {"blue": {"one_view": 3, "both_views": 0}},
}


def test_rows_flatten_both_methods():
    rows = comparison_rows(METRICS)
    assert rows == [("q2 rmse", 0.0031, 1.02), ("q2 max", 0.028, 3.14), ("extra", 1.5, None)]
    assert other_rows(METRICS) == [
        ("frames", 1800),
        ("light_sweep", True),
        ("twin_flips", "ours 0, seed 4"),
    ]
    assert grids(METRICS) == [("hidden_frames", ["one_view", "both_views"], [("blue", [3, 0])])]


def test_numbers_print_to_four_significant_digits():
    assert [format_number(v) for v in (0.0031234, 1800, None, float("nan"), True)] == [
        "0.003123",
        "1800",
        "n/a",
        "n/a",
        "yes",
    ]


def test_markdown_and_html_show_every_metric():
    page = TaskPage(
        "2.1",
        "Joint state estimation",
        "Measured `q2`.",
        METRICS,
        {"t.md": "| a | b |\n|---|---|\n| 1 | 2 |\n\nclipped as the original"},
        {"q2.png": b"\x89PNG fake"},
        12.5,
    )
    md = markdown([page], {"duration_s": 60, "seed": 0}, "annotated.gif")
    assert "| q2 RMSE | 0.0031 rad | 1.02 rad |" in md
    assert "| frames estimated as the twin configuration | 0 | 4 |" in md
    assert "![2.1 q2.png](2.1/q2.png)" in md and "(annotated.gif)" in md
    assert "| blue | 3 | 0 |" in md and "| frames a joint sphere was hidden | in one view |" in md
    text = html_page([page], {"duration_s": 60, "seed": 0}, ("annotated.gif", b"GIF89a"))
    assert "data:image/png;base64," in text and "data:image/gif;base64," in text
    assert "<code>q2</code>" in text and "clipped as the original" in text
    assert not re.search(r"src='(?!data:)", text)  # self-contained


def test_labels_units_and_rounding():
    assert label("ours_without_null_space") == "armvision without null space"
    assert label("box_in_the_way_setup") == "box in the way: set-up"
    assert label("q2_rmse_rad") == "q2 RMSE" and label("some_new_key") == "some new key"
    assert unit_of(("q2", "rmse")) == "rad" and unit_of(("target", "max")) == "m"
    assert unit_of(("box_in_the_way_setup", "duration_s")) == "s"
    assert unit_of(("ratio_to_without_null_space", "rms")) == ""
    assert unit_of(("identity_accuracy",)) == "%" and unit_of(("frames",)) == ""
    assert format_value(2.8453033847524747, "m") == "2.85 m"
    assert format_value(0.0032125147556345515, "m") == "3.21 mm"
    assert format_value(-0.01204, "m") == "-12 mm"
    assert format_value(0.0018193370380730565, "rad") == "0.00182 rad"
    assert format_value(0.999, "%") == "99.9 %" and format_value(12, "m") == "12"
    assert format_value([2.8453033847524747, -0.5111909318275301, 5.542], "m") == (
        "(2.85, -0.511, 5.54) m"
    )
    assert format_value([0.08333333333333333, 1.0], "s") == "(0.0833, 1) s"
    assert format_value(None, "s") == "n/a" and format_value(True) == "yes"


FOLLOW = {
    "ours": {"rms": 0.368, "max": 0.742, "min_clearance": 1.57},
    "seed": {"rms": 1.21, "max": 2.81, "min_clearance": 3.01},
    "ours_without_null_space": {"rms": 0.37, "max": 0.75, "min_clearance": 1.56},
    "window_s": [5.0, 60.0],
    "target_lost_frames": {"ours": 0, "ours_without_null_space": 0, "seed": 2},
    "excess": {
        "ours": {"rms": 0.0053, "max": 0.016},
        "ours_without_null_space": {"rms": 0.006, "max": 0.02},
        "seed": {"rms": 1.01, "max": 2.17},
    },
    "ratio_to_without_null_space": {"rms": 0.99, "max": 1.0},
    "box_in_the_way": {
        "ours": {"min_clearance": 0.3305, "max_distance_settled": 0.19},
        "ours_without_null_space": {"min_clearance": -0.01204, "max_distance_settled": 0.04},
    },
    "box_in_the_way_setup": {"box_base": [2.8453033847524747, -0.51, 5.54], "duration_s": 30.0},
}


def test_a_closed_loop_task_shows_one_table_by_method():
    table = results_table(FOLLOW)
    assert table.header == [
        "result",
        "armvision",
        "armvision without null space",
        "seed team's method",
    ]
    rows = {row[0]: row[1:] for row in table.rows}
    assert rows["RMS"] == ["0.368 m", "0.37 m", "1.21 m"]
    assert rows["frames with the sphere lost"] == ["0", "0", "2"]
    assert rows["beyond the reach bound: RMS"] == ["5.3 mm", "6 mm", "1.01 m"]
    assert rows["box in the way: least clearance to the box"] == ["0.331 m", "-12 mm", ""]
    run = {row[0]: row[1] for row in run_table(FOLLOW).rows}
    assert run == {
        "scored window": "(5, 60) s",
        "ratio to without null space": "RMS 0.99, max 1",
        "box in the way: set-up": "box (2.85, -0.51, 5.54) m, duration 30 s",
    }
    assert "ours_without_null_space" not in markdown(
        [TaskPage("4.2", "Null-space control", "", FOLLOW, {}, {}, 1.0)], {}
    )


def test_held_frames_show_only_the_scored_joints():
    metrics = {**METRICS, "held_frames": {"q1": 12, "q2": 0}}
    run = {row[0]: row[1] for row in run_table(metrics).rows}
    assert run["frames an angle was held (the images did not determine it)"] == "q2 0"


def test_the_top_of_the_report_leads_with_the_results():
    summary = {
        "tasks": {
            "4.2": {
                "title": "Null-space control",
                "ee_to_sphere_rms_m": {
                    "ours": 0.368,
                    "ours_without_null_space": 0.37,
                    "seed": 1.21,
                },
                "reach_bound_rms_m": 0.366,
                "ours_render_ms": 9.6,
                "ms_per_frame": {"ours": 3.5, "seed": 2.0},
            }
        }
    }
    page = TaskPage("4.2", "Null-space control", "", FOLLOW, {}, {}, 61.0)
    table = lead_table([page], summary)
    assert table.header == ["task", "result", "armvision", "seed team's method"]
    assert table.rows == [
        ["4.2 Null-space control", "end effector to sphere: RMS", "0.368 m", "1.21 m"],
        ["", "end effector to sphere: RMS, without null space", "0.37 m", ""],
        ["", "reach bound RMS (the least any controller can do)", "0.366 m", "0.366 m"],
        ["", "box in the way: least clearance to the box", "0.331 m", ""],
        ["", "box in the way: least clearance to the box, without null space", "-12 mm", ""],
    ]
    text = html_page([page], summary)
    top = text.split("<h2")[0]
    assert "<a href='#task-4.2'>4.2 Null-space control</a>" in top and "ms" not in top.split(
        "<table>"
    )[1].replace("mm", "")
    assert "<th class='num ours'>armvision</th>" in top
    assert "Wall time per task: 4.2 61.0 s." in top


def test_a_plugin_gets_its_own_column_its_table_and_a_note():
    from armvision.report.tables import lead_table, plugin_notes, plugin_table, results_table

    failed = {"total": 2, "raised": 2, "not_finite": 0, "wrong_shape": 0, "timeout": 0}
    metrics = {
        "ours": {"q2": {"rmse": 0.01}},
        "seed": {"q2": {"rmse": 0.5}},
        "mine": {"q2": {"rmse": 0.2}, "failed_frames": failed},
        "frames": 6,
        "twin_flips": {"ours": 0, "seed": 3, "mine": 1},
        "plugins": {"mine": {"factory": "joints m:f", "failed_frames": 2, "first_failure": "x"}},
    }
    table = results_table(metrics)
    assert table.header == ["result", "armvision", "seed team's method", "mine (plug-in)"]
    rows = {row[0]: row[1:] for row in table.rows}
    assert rows["frames estimated as the twin configuration"] == ["0", "3", "1"]
    assert rows["frames the plug-in failed on raised"] == ["", "", "2"]
    assert plugin_table(metrics).rows == [["mine", "joints m:f", "2", "x"]]
    (note,) = plugin_notes(metrics)
    assert "**mine** (plug-in) failed on 2 of 6 frames" in note
    summary = {
        "tasks": {"2.1": {"title": "t", "q2_rmse_rad": {"ours": 0.01, "seed": 0.5, "mine": 0.2}}},
        "plugins": {"mine": {"joints": "m:f", "tasks": ["2.1"]}},
    }
    page = TaskPage("2.1", "t", "", metrics, {}, {}, 1.0)
    lead = lead_table([page], summary)
    assert lead.header[-1] == "mine (plug-in)" and lead.rows[0][2:] == [
        "0.01 rad",
        "0.5 rad",
        "0.2 rad",
    ]


def test_the_old_import_path_keeps_every_name():
    # The labels and tables moved out of page.py; page re-exports them (issue 12).
    from armvision.report import labels, page, tables

    for name in page.__all__:
        home = next((m for m in (labels, tables) if hasattr(m, name)), page)
        assert getattr(page, name) is getattr(home, name), name
    assert {"TaskPage", "format_value", "lead_table", "html_page"} <= set(page.__all__)

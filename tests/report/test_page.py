import re

from armvision.report.page import (
    TaskPage,
    comparison_rows,
    format_number,
    grids,
    html_page,
    markdown,
    other_rows,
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
    assert "| q2 rmse | rad | 0.0031 | 1.02 |" in md
    assert "![2.1 q2.png](2.1/q2.png)" in md and "(annotated.gif)" in md
    assert "| blue | 3 | 0 |" in md
    text = html_page([page], {"duration_s": 60, "seed": 0}, ("annotated.gif", b"GIF89a"))
    assert "data:image/png;base64," in text and "data:image/gif;base64," in text
    assert "<code>q2</code>" in text and "clipped as the original" in text
    assert not re.search(r"src='(?!data:)", text)  # self-contained

"""Figures and ``series.csv`` columns of the closed loops of tasks 3.2 and 4.2."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from armvision.control.servo import reach_bound
from armvision.report.plots import OTHERS, line_plot, xyz_plot
from armvision.robot import make_arm
from armvision.tasks.follow_score import window_start
from armvision.tasks.loop_record import LoopRecord

Array = np.ndarray

#: Line styles of the loops' series.
STYLES = {
    "sphere_true": {"color": "#222222", "lw": 2.2, "alpha": 0.45},
    "sphere_est": {"color": "#e07b00", "lw": 0.9, "ls": "--"},
    "ours_true": {"color": "#1f5fbf", "lw": 1.1},
    "ours_est": {"color": "#1f5fbf", "lw": 0.8, "ls": ":"},
    "no_null": {"color": "#7a3fb0", "lw": 0.9},
    "seed_true": {"color": "#c2185b", "lw": 0.9, "alpha": 0.8},
    "box": {"color": "#6d4c41", "lw": 1.4, "ls": "-."},
}


def xyz_figures(task: str, records: dict[str, LoopRecord], *, with_box: bool) -> dict[str, Any]:
    """x, y, z of the end effectors and the sphere (and box), the distance and its excess."""
    ours = records["ours"]
    figures = {}
    for k, axis in enumerate("xyz"):
        series: dict[str, tuple[Array, dict]] = {
            "sphere (true)": (ours.target_true[:, k], STYLES["sphere_true"]),
            "sphere (armvision's estimate)": (ours.target_est[:, k], STYLES["sphere_est"]),
            "EE armvision (true)": (ours.ee_true[:, k], STYLES["ours_true"]),
            "EE armvision (estimate)": (ours.ee_est[:, k], STYLES["ours_est"]),
        }
        if "ours_without_null_space" in records:
            series["EE without null space (true)"] = (
                records["ours_without_null_space"].ee_true[:, k],
                STYLES["no_null"],
            )
        series["EE seed (true)"] = (records["seed"].ee_true[:, k], STYLES["seed_true"])
        for name, style in _plugin_styles(records).items():
            series[f"EE {name} (true)"] = (records[name].ee_true[:, k], style)
        if with_box:
            series["box (true)"] = (ours.box_true[:, k], STYLES["box"])
        fig = xyz_plot(
            ours.t,
            series,
            axis=axis,
            title=f"Task {task}: end effector and sphere, {axis} (closed loop by vision)",
        )
        low, high = fig.axes[0].get_ylim()
        fig.axes[0].set_ylim(low, high + 0.35 * (high - low))  # room for the legend
        figures[f"{axis}.png"] = fig
    bound = reach_bound(make_arm(), ours.target_true)
    distance_series: dict[str, tuple[Array, dict]] = {
        "armvision": (ours.distance, STYLES["ours_true"]),
    }
    if "ours_without_null_space" in records:
        distance_series["without null space"] = (
            records["ours_without_null_space"].distance,
            STYLES["no_null"],
        )
    distance_series["seed"] = (records["seed"].distance, STYLES["seed_true"])
    for name, style in _plugin_styles(records).items():
        distance_series[name] = (records[name].distance, style)
    distance_series["reach bound (least possible)"] = (
        bound,
        {"color": "#888888", "lw": 2.0, "ls": "--"},
    )
    figures["distance.png"] = line_plot(
        ours.t,
        distance_series,
        ylabel="EE to sphere centre (m, true)",
        title=f"Task {task}: true end-effector-to-sphere distance",
    )
    excess_series = {
        name: (1e3 * (rec.distance - bound), style)
        for name, (rec, style) in {
            "armvision": (ours, STYLES["ours_true"]),
            "without null space": (records.get("ours_without_null_space"), STYLES["no_null"]),
        }.items()
        if rec is not None
    }
    fig = line_plot(
        ours.t,
        excess_series,
        ylabel="distance - reach bound (mm)",
        title=f"Task {task}: distance in excess of the least possible (armvision; the seed's "
        "is off this scale)",
    )
    settled = ours.t >= window_start(ours.t)
    scale = float(np.nanmax(np.abs(1e3 * (ours.distance - bound)[settled]), initial=1.0))
    fig.axes[0].set_ylim(-0.2 * scale, 1.5 * scale)
    figures["excess.png"] = fig
    return figures


def series(records: dict[str, LoopRecord], *, with_box: bool) -> dict[str, Array]:
    """The loops' columns of ``series.csv``."""
    ours = records["ours"]
    out: dict[str, Array] = {"t": ours.t}
    for k, axis in enumerate("xyz"):
        out[f"sphere_true_{axis}"] = ours.target_true[:, k]
        if with_box:
            out[f"box_true_{axis}"] = ours.box_true[:, k]
    out["reach_bound"] = reach_bound(make_arm(), ours.target_true)
    for name, rec in records.items():
        for k, axis in enumerate("xyz"):
            out[f"{name}_ee_true_{axis}"] = rec.ee_true[:, k]
            out[f"{name}_ee_est_{axis}"] = rec.ee_est[:, k]
            out[f"{name}_sphere_est_{axis}"] = rec.target_est[:, k]
            if with_box:
                out[f"{name}_box_est_{axis}"] = rec.box_est[:, k]
        for j in range(4):
            out[f"{name}_q{j + 1}_command"] = rec.q_command[:, j]
        out[f"{name}_distance"] = rec.distance
        if with_box:
            out[f"{name}_clearance_true"] = rec.clearance_true
        if rec.failures is not None:
            out[f"{name}_failure"] = rec.failures.codes.astype(float)
    return out


def _plugin_styles(records: dict[str, LoopRecord]) -> dict[str, dict]:
    """A line style for each plug-in loop (those with a failure log), in turn."""
    names = [name for name, rec in records.items() if rec.failures is not None]
    return {name: {"color": OTHERS[k % len(OTHERS)], "lw": 1.0} for k, name in enumerate(names)}


def clearance_figure(records: dict[str, LoopRecord], required_m: float) -> Figure:
    """Task 4.2: the smallest gap between any arm part and the box, every loop."""
    clear_series: dict[str, tuple[Array, dict]] = {
        "armvision (true)": (records["ours"].clearance_true, STYLES["ours_true"]),
        "armvision (its estimate)": (records["ours"].clearance_est, STYLES["ours_est"]),
        "without null space (true)": (
            records["ours_without_null_space"].clearance_true,
            STYLES["no_null"],
        ),
        "seed (true)": (records["seed"].clearance_true, STYLES["seed_true"]),
    }
    return line_plot(
        records["ours"].t,
        clear_series,
        ylabel="arm to box surface (m)",
        title=f"Task 4.2: smallest gap between any arm part and the box (dotted: {required_m} m)",
        hline=required_m,
    )


def example_images(rec: LoopRecord) -> dict[str, Array]:
    """The loop's middle frame: both camera images and the annotated pair."""
    return {
        "frame_camera1.png": rec.example[0],
        "frame_camera2.png": rec.example[1],
        "frame_annotated.png": rec.example[2],
    }

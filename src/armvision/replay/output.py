"""Scores and files of a replay: ``metrics.json``, ``estimates.csv``, plots, the summary."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from armvision import record
from armvision.io import AtomicWriter, check_writable_dir
from armvision.kinematics import fk
from armvision.replay.run import (
    Replay,
)
from armvision.robot import make_arm
from armvision.tasks.metrics import joint_stats, twin_flips
from armvision.vision.methods import method_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure

Array = np.ndarray


def _distance_stats(estimate: Array, true: Array) -> dict[str, Any]:
    """RMSE and largest of the 3D distance where both are known (None: no such pair)."""
    d = np.linalg.norm(estimate - true, axis=1)
    d = d[np.isfinite(d)]
    if not d.size:
        return {"rmse": None, "max": None, "frames": 0}
    return {"rmse": float(np.sqrt(np.mean(d**2))), "max": float(d.max()), "frames": int(d.size)}


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _json_stats(block: dict[str, Any]) -> dict[str, Any]:
    return {k: _finite_or_none(v) if isinstance(v, float) else v for k, v in block.items()}


def metrics(result: Replay) -> dict[str, Any]:
    """``metrics.json``: the pairs, each method's failures and, with truth, its errors.

    Joint errors are as task 2.1's (per joint RMSE, max, p95, rad, q1 wrapped), over the
    pairs where both the estimate and the truth exist; target and box errors as 2.2's
    (RMSE and largest distance, m).
    """
    n = len(result.t)
    truth = result.truth
    joints = (2, 3, 4) if result.settings.fixed_q1 is not None else (1, 2, 3, 4)
    out: dict[str, Any] = {
        "bag": str(result.bag),
        "pairs": n,
        "unpaired": {"camera1": result.unpaired[0], "camera2": result.unpaired[1]},
        "pair_tolerance_s": result.settings.pair_tolerance_s,
        "camera_topics": list(result.topics.cameras),
        "transports": list(result.topics.transports),
        "duration_s": float(result.t[-1]) if n else 0.0,
        "variant": result.settings.variant,
        "fixed_q1": result.settings.fixed_q1,
        "prior": result.settings.prior,
        "methods": list(result.methods),
        "truth": {
            "joints": record.JOINT_STATES if truth.q is not None else None,
            "target": truth.target_source,
            "box": truth.box_source,
        },
        "scored": truth.q is not None or truth.target is not None,
    }
    ee_true = None
    if truth.q is not None:
        arm = make_arm(result.settings.variant)
        ee_true = np.array(
            [fk(arm, q) if np.isfinite(q).all() else np.full(3, np.nan) for q in truth.q]
        ).reshape(-1, 3)
    for name, s in result.methods.items():
        block: dict[str, Any] = {
            "no_answer_frames": int(np.count_nonzero(s.no_answer)),
            "no_robot_frames": int(np.count_nonzero(s.no_robot)),
            "flagged_frames": int(np.count_nonzero(s.flagged)),
            "lost_frames": int(np.count_nonzero(np.isnan(s.target[:, 0]))),
        }
        if truth.q is not None and ee_true is not None:
            ok = np.isfinite(s.q).all(axis=1) & np.isfinite(truth.q).all(axis=1)
            block |= {
                k: _json_stats(v) for k, v in joint_stats(s.q[ok], truth.q[ok], joints).items()
            }
            block["joint_frames"] = int(np.count_nonzero(ok))
            block["twin_flips"] = twin_flips(s.q[ok], truth.q[ok]) if ok.any() else 0
            block["ee"] = _distance_stats(s.ee, ee_true)
        if truth.target is not None:
            block["target"] = _distance_stats(s.target, truth.target)
        if truth.box is not None:
            block["box"] = _distance_stats(s.box, truth.box)
        out[name] = block
    recorded: dict[str, Any] = {}
    for name, s in result.methods.items():
        if method_name_or_none(name) != "ours":
            continue
        if result.recorded_q is not None:
            d = np.abs(s.q - result.recorded_q)
            finite = np.isfinite(d)
            recorded["q_max_abs_rad"] = float(d[finite].max()) if finite.any() else None
            recorded["q_frames"] = int(np.count_nonzero(np.isfinite(d).all(axis=1)))
        for key, series in (("target", result.recorded_target), ("box", result.recorded_box)):
            if series is not None:
                dist = _distance_stats(getattr(s, key), series)
                recorded[f"{key}_max_m"] = dist["max"]
        if recorded:
            out["replay_vs_recorded"] = {"method": name, **recorded}
        break
    return out


def method_name_or_none(name: str) -> str | None:
    """The canonical built-in name of ``name``, or None for another method."""
    try:
        return method_name(name)
    except ValueError:
        return None


def columns(result: Replay) -> dict[str, Array]:
    """The columns of ``estimates.csv`` (one row per pair)."""
    cols: dict[str, Array] = {
        "t": result.t,
        "stamp1_ns": result.stamps_ns[:, 0],
        "stamp2_ns": result.stamps_ns[:, 1],
    }
    truth = result.truth
    if truth.q is not None:
        for j in range(4):
            cols[f"q{j + 1}_true"] = truth.q[:, j]
    for key, series in (("sphere", truth.target), ("box", truth.box)):
        if series is not None:
            for k, axis in enumerate("xyz"):
                cols[f"{key}_true_{axis}"] = series[:, k]
    for name, s in result.methods.items():
        for j in range(4):
            cols[f"{name}_q{j + 1}"] = s.q[:, j]
        for key, series in (("ee", s.ee), ("sphere", s.target), ("box", s.box)):
            for k, axis in enumerate("xyz"):
                cols[f"{name}_{key}_{axis}"] = series[:, k]
        cols[f"{name}_flagged"] = s.flagged.astype(int)
        cols[f"{name}_no_answer"] = s.no_answer.astype(int)
    return cols


def csv_text(cols: dict[str, Array]) -> str:
    """Comma-separated columns with a header row; NaN as an empty field."""

    def cell(x: Any) -> str:
        if isinstance(x, (int, np.integer)):
            return str(int(x))
        x = float(x)
        return repr(x) if math.isfinite(x) else ""

    names = list(cols)
    rows = zip(*(cols[k] for k in names), strict=True)
    lines = [",".join(names), *(",".join(cell(x) for x in row) for row in rows)]
    return "\n".join(lines) + "\n"


_COLOURS = ("#1f5fbf", "#e07b00", "#2a9d4b", "#9b3bb5", "#b00020")


def _figure(rows: int) -> tuple[Figure, Array]:
    from matplotlib.figure import Figure  # only when writing: worker processes start faster

    fig = Figure(figsize=(8.0, 1.9 * rows + 0.6), dpi=110, layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True))
    return fig, axes


def joints_figure(result: Replay) -> Figure:
    """q1..q4 of every method over time, with the truth when the bag has it."""
    fig, axes = _figure(4)
    for j, ax in enumerate(axes):
        if result.truth.q is not None:
            ax.plot(result.t, result.truth.q[:, j], color="#222222", lw=1.2, label="true")
        for (name, s), colour in zip(result.methods.items(), _COLOURS, strict=False):
            ax.plot(result.t, s.q[:, j], color=colour, lw=0.9, label=name)
        ax.set_ylabel(f"q{j + 1} (rad)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=4)
    axes[0].set_title(f"joint angles replayed from {result.bag.name}", fontsize=10)
    axes[-1].set_xlabel("t (s)")
    return fig


def targets_figure(result: Replay) -> Figure:
    """The sphere's (solid) and the box's (dashed) x, y, z by every method, and true."""
    fig, axes = _figure(3)
    for k, (ax, axis) in enumerate(zip(axes, "xyz", strict=True)):
        for key, ls, true in (
            ("target", "-", result.truth.target),
            ("box", "--", result.truth.box),
        ):
            label = "sphere" if key == "target" else "box"
            if true is not None:
                ax.plot(result.t, true[:, k], color="#222222", lw=1.2, ls=ls, label=f"{label} true")
            for (name, s), colour in zip(result.methods.items(), _COLOURS, strict=False):
                values = getattr(s, key)[:, k]
                ax.plot(result.t, values, color=colour, lw=0.9, ls=ls, label=f"{label} {name}")
        ax.set_ylabel(f"{axis} (m, base)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[0].set_title(f"target sphere and box replayed from {result.bag.name}", fontsize=10)
    axes[-1].set_xlabel("t (s)")
    return fig


def write(result: Replay, out: str | Path) -> list[Path]:
    """Write ``estimates.csv``, ``metrics.json``, ``joints.png`` and ``targets.png`` at once.

    Returns the paths written.
    """
    with AtomicWriter(out) as writer:
        writer.write_text("estimates.csv", csv_text(columns(result)))
        writer.write_json("metrics.json", metrics(result))
        for name, figure in (
            ("joints.png", joints_figure(result)),
            ("targets.png", targets_figure(result)),
        ):
            figure.savefig(writer.temp_path(name), format="png")
    return writer.committed


def check_out(out: str | Path) -> Path:
    """Refuse an ``--out`` that cannot be written, before any work (creates nothing)."""
    return check_writable_dir(out)


def default_jobs() -> int:
    """Processes to use when not told: up to 2 of the cores this process may use."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(2, cores))


def summary(result: Replay, written: Sequence[Path]) -> str:
    """What ``armvision replay`` prints: pairs, unpaired images, files, headline errors."""
    one, two = result.unpaired
    lines = [
        f"replayed {len(result.t)} camera pairs from {result.bag} "
        f"({one} camera 1 and {two} camera 2 images unpaired) with {', '.join(result.methods)}"
    ]
    scores = metrics(result)
    for name in result.methods:
        block = scores[name]
        parts = []
        joints = [k for k in ("q1", "q2", "q3", "q4") if k in block]
        if joints:
            worst = [block[k]["rmse"] for k in joints if block[k]["rmse"] is not None]
            if worst:
                parts.append(f"joint RMSE up to {max(worst):.3f} rad")
        if "target" in block and block["target"]["rmse"] is not None:
            parts.append(f"sphere RMSE {block['target']['rmse']:.3f} m")
        if block["no_answer_frames"]:
            parts.append(f"{block['no_answer_frames']} pairs without an answer")
        if parts:
            lines.append(f"  {name}: " + ", ".join(parts))
    if written:
        folder = written[0].parent
        lines.append(f"wrote {', '.join(p.name for p in written)} to {folder}")
    return "\n".join(lines)

"""The robustness benchmark's figures: error against severity, and example images."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from matplotlib.figure import Figure

from armvision import corruptions
from armvision.report.plots import OURS, SEED
from armvision.tasks.robustness.plan import CLEAN, JOINT_FLOOR_M, TARGET_FLOOR_M
from armvision.tasks.robustness.tables import PRIMARY, PRIMARY_P95, _find, _reference

Array = np.ndarray


def error_figure(cells: list[dict], families: Sequence[str], estimator: str) -> Figure:
    """Median (solid) and p95 (dashed) error against severity, a panel per family."""
    key, label = PRIMARY[estimator]
    key95 = PRIMARY_P95[estimator]
    cols = 5
    rows = int(np.ceil(len(families) / cols))
    fig = Figure(figsize=(11.0, 2.1 * rows + 0.6), dpi=100, layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, sharey=True)).ravel()
    severities = (0, *corruptions.SEVERITIES)
    for ax, family in zip(axes, families, strict=False):
        for method, colour in (("ours", OURS), ("seed", SEED)):
            ref = _find(cells, _reference(family), 0, estimator, method)
            cs = [ref] + [_find(cells, family, s, estimator, method) for s in severities[1:]]
            med = [np.nan if c[key] is None else c[key] for c in cs]
            p95 = [np.nan if c[key95] is None else c[key95] for c in cs]
            ax.plot(severities, med, "o-", color=colour, lw=1.2, ms=3, label=f"{method} median")
            ax.plot(severities, p95, "--", color=colour, lw=0.9, label=f"{method} p95")
        ax.set_yscale("log")
        ax.set_title(family, fontsize=9)
        ax.grid(alpha=0.3, which="both", lw=0.4)
        ax.axhline(
            TARGET_FLOOR_M if estimator == "targets" else JOINT_FLOOR_M,
            color="#b00020",
            lw=0.7,
            ls=":",
        )
    for ax in axes[len(families) :]:
        ax.set_visible(False)
    for ax in axes[::cols]:
        ax.set_ylabel(f"{label} (m)", fontsize=8)
    fig.suptitle(
        f"{estimator}: {label} and p95 error against severity (0 = clean; red: the "
        f"silent-failure floor)",
        fontsize=10,
    )
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower right", fontsize=8, ncol=4, frameon=False)
    return fig


def example_mosaic(examples: dict[str, list[Array]], crop: int = 160) -> Array:
    """Camera 1 of the first pose, one row per family: clean, then severities 1 to 5."""
    clean = examples.get(CLEAN, [None])[0]
    rows = []
    for family, images in examples.items():
        if family == CLEAN:
            continue
        tiles = [clean, *images] if clean is not None else images
        row = []
        for image in tiles:
            tile = cv2.resize(image[40:560, 140:660], (crop, crop), interpolation=cv2.INTER_AREA)
            row.append(tile)
        strip = np.hstack(row)
        label = np.full((18, strip.shape[1], 3), 255, np.uint8)
        cv2.putText(label, family, (4, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
        rows.append(np.vstack([label, strip]))
    return np.vstack(rows)

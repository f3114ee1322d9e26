"""Figures of the tasks, drawn headless (matplotlib's Agg canvas, no pyplot state)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.figure import Figure

Array = np.ndarray

OURS = "#1f5fbf"
SEED = "#e07b00"
TRUE = "#222222"
COMMAND = "#9a9a9a"
#: Colours of further methods (plug-ins), in turn.
OTHERS = ("#2e7d32", "#8e24aa", "#00838f", "#c62828", "#6d4c41")


def _figure(rows: int = 1, height: float = 3.2, ratios: Sequence[float] | None = None):
    fig = Figure(figsize=(8.0, height), dpi=110, layout="constrained")
    kw = {"height_ratios": ratios} if ratios else {}
    axes = fig.subplots(rows, 1, sharex=True, gridspec_kw=kw)
    return fig, np.atleast_1d(axes)


def joint_plot(
    t: Array,
    *,
    joint: int,
    true: Array,
    commanded: Array,
    ours: Array,
    seed: Array | None,
    title: str,
    others: dict[str, Array] | None = None,
) -> Figure:
    """One joint's angle over time (true, commanded, ours, seed) and the errors below.

    ``others``: more methods' estimates (plug-ins), by name.
    """
    fig, (top, bottom) = _figure(2, 4.6, ratios=(2.2, 1.0))
    top.plot(t, commanded, color=COMMAND, lw=2.4, ls="--", label="commanded")
    top.plot(t, true, color=TRUE, lw=1.0, label="true")
    if seed is not None:
        top.plot(t, seed, color=SEED, lw=0.9, alpha=0.85, label="seed baseline")
    for k, (name, values) in enumerate((others or {}).items()):
        top.plot(t, values, color=OTHERS[k % len(OTHERS)], lw=0.9, label=name)
    top.plot(t, ours, color=OURS, lw=1.1, label="armvision")
    top.set_ylabel(f"q{joint} (rad)")
    top.set_title(title, fontsize=10)
    top.legend(loc="lower center", bbox_to_anchor=(0.5, 1.08), fontsize=8, ncol=4, frameon=False)
    top.grid(alpha=0.3)
    err_ours = _wrap(ours - true) if joint == 1 else ours - true
    rmse = float(np.sqrt(np.nanmean(err_ours**2)))
    if seed is not None:
        err_seed = _wrap(seed - true) if joint == 1 else seed - true
        rmse_seed = float(np.sqrt(np.nanmean(err_seed**2)))
        bottom.plot(
            t, err_seed, color=SEED, lw=0.8, alpha=0.7, label=f"seed (RMSE {rmse_seed:.3f})"
        )
    for k, (name, values) in enumerate((others or {}).items()):
        err = _wrap(values - true) if joint == 1 else values - true
        bottom.plot(t, err, color=OTHERS[k % len(OTHERS)], lw=0.8, label=name)
    bottom.plot(t, err_ours, color=OURS, lw=1.0, label=f"armvision (RMSE {rmse:.4f})")
    bottom.axhline(0, color=TRUE, lw=0.5)
    bottom.set_ylabel("error (rad)")
    bottom.set_xlabel("t (s)")
    bottom.grid(alpha=0.3)
    # Scaled to our error; the baseline's larger errors run off the panel.
    lim = max(0.05, 1.25 * float(np.nanmax(np.abs(err_ours))))
    bottom.set_ylim(-lim, lim)
    bottom.legend(loc="upper right", fontsize=7, ncol=2)
    return fig


def _wrap(a: Array) -> Array:
    return (a + np.pi) % (2 * np.pi) - np.pi


def xyz_plot(
    t: Array, series: dict[str, tuple[Array, dict]], *, axis: str, title: str, unit: str = "m"
) -> Figure:
    """One coordinate over time for several labelled series ``name -> (values, style)``."""
    fig, (ax,) = _figure(1, 3.2)
    for label, (values, style) in series.items():
        ax.plot(t, values, label=label, **style)
    ax.set_ylabel(f"{axis} ({unit}, base frame)")
    ax.set_xlabel("t (s)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=min(4, len(series)))
    return fig


def line_plot(
    t: Array,
    series: dict[str, tuple[Array, dict]],
    *,
    ylabel: str,
    title: str,
    hline: float | None = None,
) -> Figure:
    """Several labelled series against time, with an optional horizontal reference."""
    fig, (ax,) = _figure(1, 3.2)
    for label, (values, style) in series.items():
        ax.plot(t, values, label=label, **style)
    if hline is not None:
        ax.axhline(hline, color="#b00020", lw=0.8, ls=":")
    ax.set_ylabel(ylabel)
    ax.set_xlabel("t (s)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def coordinate_plot(
    t: Array,
    *,
    axis: str,
    true: Array,
    ours: Array,
    seed: Array | None,
    title: str,
    what: str = "sphere centre",
    others: dict[str, Array] | None = None,
) -> Figure:
    """One coordinate of a position over time (true, ours, seed) and the errors below.

    ``others``: more methods' estimates (plug-ins), by name.

    NaN in ``ours`` (a frame where the object was not found) leaves a gap, marked by a
    red tick under the error panel.
    """
    fig, (top, bottom) = _figure(2, 4.6, ratios=(2.2, 1.0))
    top.plot(t, true, color=TRUE, lw=2.2, alpha=0.55, label="true")
    if seed is not None:
        top.plot(t, seed, color=SEED, lw=0.9, alpha=0.85, label="seed baseline")
    for k, (name, values) in enumerate((others or {}).items()):
        top.plot(t, values, color=OTHERS[k % len(OTHERS)], lw=0.9, label=name)
    top.plot(t, ours, color=OURS, lw=1.1, label="armvision")
    top.set_ylabel(f"{what} {axis} (m, base frame)")
    top.set_title(title, fontsize=10)
    top.legend(loc="lower center", bbox_to_anchor=(0.5, 1.08), fontsize=8, ncol=3, frameon=False)
    top.grid(alpha=0.3)
    err_ours = ours - true
    finite = np.isfinite(err_ours)
    rmse = float(np.sqrt(np.mean(err_ours[finite] ** 2))) if finite.any() else float("nan")
    if seed is not None:
        err_seed = seed - true
        found = np.isfinite(err_seed)
        label = "seed (not found)"
        if found.any():
            label = f"seed (RMSE {float(np.sqrt(np.mean(err_seed[found] ** 2))):.3f} m)"
        bottom.plot(t, err_seed, color=SEED, lw=0.8, alpha=0.7, label=label)
    bottom.plot(t, err_ours, color=OURS, lw=1.0, label=f"armvision (RMSE {rmse:.4f} m)")
    bottom.axhline(0, color=TRUE, lw=0.5)
    bottom.set_ylabel(f"{axis} error (m)")
    bottom.set_xlabel("t (s)")
    bottom.grid(alpha=0.3)
    # Scaled to our error; the baseline's larger errors run off the panel.
    largest = float(np.max(np.abs(err_ours[finite]))) if finite.any() else 0.0
    lim = max(0.01, 1.25 * largest)
    bottom.set_ylim(-lim, lim)
    if not finite.all():
        bottom.plot(
            t[~finite],
            np.full((~finite).sum(), -0.95 * lim),
            "|",
            color="#b00020",
            ms=6,
            label="not found",
        )
    bottom.legend(loc="upper right", fontsize=7, ncol=3)
    return fig

"""Shared helpers for the benchmark scripts: timing and a plain text table."""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: The sky's grey, filling what a shifted image leaves empty.
SKY = 178


def shift_image(image: np.ndarray, du: int, dv: int) -> np.ndarray:
    """The image moved by whole pixels (a calibration error), sky grey filling the gap."""
    out = np.full_like(image, SKY)
    h, w = image.shape[:2]
    out[max(dv, 0) : h + min(dv, 0), max(du, 0) : w + min(du, 0)] = image[
        max(-dv, 0) : h + min(-dv, 0), max(-du, 0) : w + min(-du, 0)
    ]
    return out


def error_summary(errors: object) -> dict[str, float]:
    """Median, 95th percentile and largest value of an error series (NaN left out)."""
    v = np.asarray(errors, dtype=float)
    v = v[np.isfinite(v)]
    return {
        "median": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "max": float(v.max()),
    }


def time_calls(fn: Callable[[], object], *, repeat: int, warmup: int = 3) -> np.ndarray:
    """Wall time of each of ``repeat`` calls of ``fn``, s."""
    for _ in range(warmup):
        fn()
    times = np.empty(repeat)
    for i in range(repeat):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return times


def print_table(title: str, header: list[str], rows: list[list[object]]) -> None:
    """Print rows under a header as an aligned Markdown table."""
    cells = [header] + [[f"{c:.4g}" if isinstance(c, float) else str(c) for c in r] for r in rows]
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    print(f"\n## {title}\n")
    for j, row in enumerate(cells):
        print("| " + " | ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) + " |")
        if j == 0:
            print("|" + "|".join("-" * (w + 2) for w in widths) + "|")


def machine() -> str:
    """One line describing the machine the figures come from."""
    return f"{platform.processor() or platform.machine()}, {platform.python_version()}"


def save_json(path: str | None, data: dict) -> None:
    """Write ``data`` as JSON when a path was given."""
    if path:
        Path(path).write_text(json.dumps(data, indent=2) + "\n")

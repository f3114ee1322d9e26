"""Compare two `armvision run` output folders: every JSON figure and every CSV, exactly.

    python benchmarks/compare_runs.py BEFORE_DIR AFTER_DIR

What a refactoring must leave unchanged (issue 12: "the default `armvision run` gives the
same summary.json as before"): every key of every ``*.json`` (``summary.json``, each
task's ``metrics.json``, ...) compared for equality (NaN equal to NaN), leaving out the
keys that are measurements of speed on a shared machine (names containing ``_ms``,
``ms_per``, ``per_s`` or ``wall``: ``ours_vision_ms``, ``ms_per_frame``,
``ours_iterations_per_s``, ``wall_time_s``); and every ``*.csv`` byte for byte. Prints
each difference and a last line with the counts; exits 1 when anything differs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

SPEED = ("_ms", "ms_per", "per_s", "wall")


def strip(x: Any) -> Any:
    """``x`` without the keys that measure speed."""
    if isinstance(x, dict):
        return {k: strip(v) for k, v in x.items() if not any(s in k.lower() for s in SPEED)}
    if isinstance(x, list):
        return [strip(v) for v in x]
    return x


def differences(x: Any, y: Any, path: str) -> list[str]:
    """Every place where ``x`` and ``y`` differ, as lines."""
    if type(x) is not type(y):
        return [f"{path}: {x!r} != {y!r}"]
    if isinstance(x, dict):
        out = []
        for k in sorted(set(x) | set(y)):
            if k not in x or k not in y:
                out.append(f"{path}.{k}: only in {'after' if k not in x else 'before'}")
            else:
                out += differences(x[k], y[k], f"{path}.{k}")
        return out
    if isinstance(x, list):
        if len(x) != len(y):
            return [f"{path}: {len(x)} items != {len(y)}"]
        return [
            d
            for i, (u, v) in enumerate(zip(x, y, strict=True))
            for d in differences(u, v, f"{path}[{i}]")
        ]
    if x != y and not (isinstance(x, float) and math.isnan(x) and math.isnan(y)):
        return [f"{path}: {x!r} != {y!r}"]
    return []


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args()
    found: list[str] = []
    jsons = sorted(p.relative_to(args.before) for p in args.before.rglob("*.json"))
    csvs = sorted(p.relative_to(args.before) for p in args.before.rglob("*.csv"))
    for name in jsons + csvs:
        other = args.after / name
        if not other.is_file():
            found.append(f"{name}: missing from {args.after}")
        elif name.suffix == ".csv":
            if (args.before / name).read_bytes() != other.read_bytes():
                found.append(f"{name}: differs")
        else:
            before = strip(json.loads((args.before / name).read_text()))
            found += differences(before, strip(json.loads(other.read_text())), str(name))
    for line in found:
        print(line)
    print(
        f"{len(jsons)} JSON and {len(csvs)} CSV files compared, {len(found)} differences "
        "(speed keys left out)"
    )
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())

"""Our estimators under the robustness task's time faults, with the figures issue 14 asks.

Renders task 2.1's path (both arms, targets moving, 30 Hz) as
:func:`armvision.tasks.robustness.render_trajectory` does and runs armvision's colour
joints, target detector and black-arm estimator tracking through each fault
(:func:`armvision.tasks.robustness.sequence_outcomes`), with each camera's own stamp as
the robustness task passes them, or (``--modes none``/``both``) without stamps. Prints
per fault and k: the largest error over q2..q4 (rad), the EE median (mm), the sphere
median (mm), the fraction flagged, the estimates flagged stale, the silent failures
and the crashes.

Usage::

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/time_faults.py --frames 90
"""

from __future__ import annotations

import argparse

import numpy as np

from armvision.tasks import robustness as rb
from armvision.tasks.robustness import cells as rb_cells


def _row(stamps: bool, family: str, k: int, subject: rb.Subject, frames: list) -> str:
    outcomes, estimates = rb.sequence_outcomes(frames, family, k, subject, stamps=stamps)
    cell = rb_cells._cell(subject, outcomes, rb_cells._joints(subject, "sequence"))
    stale = sum(
        bool("stale" in getattr(e, "flags", ()) or getattr(e, "stale", False))
        for e in estimates
        if e is not None
    )
    qmax = ee = sph = ""
    if subject.estimator == "targets":
        sph = f"{1e3 * cell['sphere_median_m']:.1f}" if cell["sphere_median_m"] else "-"
    else:
        q = np.array([o.q_error_rad for o in outcomes])
        qmax = f"{np.nanmax(np.abs(q)):.3f}" if np.isfinite(q).any() else "-"
        ee = f"{1e3 * cell['ee_median_m']:.1f}" if cell["ee_median_m"] else "-"
    return (
        f"{'yes' if stamps else 'no':>6} {family:>14} {k:>2} {subject.estimator:>13} "
        f"{qmax:>9} {ee:>9} {sph:>10} {cell['fraction_flagged']:>7.2f} {stale:>5} "
        f"{cell['silent_failures']:>6} {cell['crashes']:>7}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=rb.DEFAULT_FRAMES)
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--families", default="clean_sequence,lag,repeat,blank")
    parser.add_argument(
        "--modes", default="stamps", choices=("stamps", "none", "both"), help="stamps given?"
    )
    args = parser.parse_args()
    frames = rb.render_trajectory(args.frames, args.rate)
    ours = [s for s in rb.subjects() if s.method == "ours"]
    modes = {"stamps": [True], "none": [False], "both": [False, True]}[args.modes]
    print(
        f"{'stamps':>6} {'fault':>14} {'k':>2} {'estimator':>13} {'q max rad':>9} "
        f"{'EE med mm':>9} {'sph med mm':>10} {'flagged':>7} {'stale':>5} {'silent':>6} "
        f"{'crashes':>7}"
    )
    for family in args.families.split(","):
        for k in (0,) if family == rb.CLEAN_SEQUENCE else (1, 2, 3, 4, 5):
            for stamps in modes:
                for subject in ours:
                    print(_row(stamps, family, k, subject, frames), flush=True)


if __name__ == "__main__":
    main()

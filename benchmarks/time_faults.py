"""Our estimators under the robustness task's time faults, with the figures issue 14 asks.

Renders task 2.1's path (both arms, targets moving, 30 Hz) as
:func:`armvision.tasks.robustness.render_trajectory` does and runs armvision's colour
joints, target detector and black-arm estimator tracking through each fault, stamps as
the robustness task passes them (each camera's own frame time). Prints per fault and
k: the largest joint error over q2..q4 (rad), the sphere median (mm), the EE median
(mm), the fraction flagged, the stale-flagged frames and the silent failures.

Usage::

    PYTHONPATH=src MUJOCO_GL=egl python benchmarks/time_faults.py --frames 90
"""

from __future__ import annotations

import argparse

import numpy as np

from armvision.tasks import robustness as rb


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=rb.DEFAULT_FRAMES)
    parser.add_argument("--rate", type=float, default=30.0)
    parser.add_argument("--families", default="clean_sequence,lag,repeat,blank")
    parser.add_argument(
        "--modes", default="stamps", help="stamps, none or both: with each camera's stamps or without"
    )
    args = parser.parse_args()
    frames = rb.render_trajectory(args.frames, args.rate)
    ours = [s for s in rb.subjects() if s.method == "ours"]
    modes = {"stamps": [True], "none": [False], "both": [False, True]}[args.modes]
    print(
        f"{'stamps':>6} {'fault':>15} {'k':>2} {'estimator':>14} {'q max rad':>9} {'EE med mm':>9} "
        f"{'sph med mm':>10} {'flagged':>7} {'stale':>5} {'silent':>6}"
    )
    for family in args.families.split(","):
        ks = (0,) if family == rb.CLEAN_SEQUENCE else (1, 2, 3, 4, 5)
        for k in ks:
            for stamps, subject in ((m, s) for m in modes for s in ours):
                rows = rb.sequence_outcomes(frames, family, k, subject, stamps=stamps)
                outcomes, estimates = rows
                joints = rb._joints(subject, "sequence")
                cell = rb._cell(subject, outcomes, joints)
                stale = sum("stale" in getattr(e, "flags", ()) or getattr(e, "stale", False)
                            for e in estimates if e is not None)
                if subject.estimator == "targets":
                    qmax, ee = "", ""
                    sph = f"{1e3 * cell['sphere_median_m']:.1f}" if cell["sphere_median_m"] else "-"
                else:
                    q = np.array([o.q_error_rad for o in outcomes])
                    qmax = f"{np.nanmax(np.abs(q)):.3f}" if np.isfinite(q).any() else "-"
                    ee = f"{1e3 * cell['ee_median_m']:.1f}" if cell["ee_median_m"] else "-"
                    sph = ""
                print(
                    f"{'yes' if stamps else 'no':>6} {family:>15} {k:>2} {subject.estimator:>14} {qmax:>9} {ee:>9} {sph:>10} "
                    f"{cell['fraction_flagged']:>7.2f} {stale:>5} {cell['silent_failures']:>6}",
                    flush=True,
                )


if __name__ == "__main__":
    main()

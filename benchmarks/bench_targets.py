"""Target detector: identity and accuracy on random placements, and speed.

    python benchmarks/bench_targets.py [--placements 320] [--seed 0] [--frames 300]
                                       [--overlap 0.4] [--json F]

Figures asked by issue 4:
- over 300 or more seeded random placements of the sphere and the box in the region the
  targets move through (S(t) and B(t) of SPEC section 3, widened by their sizes), a share
  of them overlapping in one view, the arm at random q, the light at a random level:
  identity right in 98 % or more, and the position errors; single frames, no previous
  estimate;
- speed: target detection median 3 ms or less per frame pair, on frames of the task 2.2
  run rendered beforehand: ``estimate_frames`` on prepared colour frames (the detection
  cost; the HSV conversion is shared with the joint estimator) and ``estimate`` from raw
  images, both tracking (with the previous estimate, as task 2.2 runs) and on single
  frames; the seed baseline beside.

Identity is right in a placement when no object reported is nearer the other's true
centre than its own, and each object that is at least a quarter visible in some view
(ray-cast truth, ``World.visible_fractions``) is reported.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from _table import machine, print_table, save_json  # noqa: E402

from armvision.camera import CAMERAS  # noqa: E402
from armvision.robot import BASE_IN_WORLD, make_arm  # noqa: E402
from armvision.sim import World  # noqa: E402
from armvision.sim.trajectories import task21  # noqa: E402
from armvision.target_paths import box_path_base, sphere_path_base  # noqa: E402
from armvision.target_shapes import TARGETS  # noqa: E402
from armvision.vision.baseline.merge import NoAnswer  # noqa: E402
from armvision.vision.baseline.targets import SeedTargetDetector  # noqa: E402
from armvision.vision.segment import ColourFrame  # noqa: E402
from armvision.vision.targets import TargetDetector, TargetEstimate  # noqa: E402

#: An object counts as visible when at least this fraction of it shows in some view.
VISIBLE = 0.25
#: Clearance kept between the sphere and the box (they are solid), m.
CLEARANCE = 0.05


def region() -> tuple[np.ndarray, np.ndarray]:
    """Bounds (low, high) of the sphere's and box's centres along S(t), B(t), base frame,
    widened by the objects' half-sizes."""
    t = np.linspace(0, 30, 601)
    paths = np.vstack([sphere_path_base(t), box_path_base(t)])
    margin = np.array([0.4, 0.4, 0.4])
    return paths.min(axis=0) - margin, paths.max(axis=0) + margin


def box_distance(p: np.ndarray, box: np.ndarray) -> float:
    """Distance from point ``p`` to the solid box centred at ``box``, m."""
    half = np.asarray(TARGETS.box_size) / 2
    return float(np.linalg.norm(np.maximum(np.abs(p - box) - half, 0.0)))


def placement(rng: np.random.Generator, low: np.ndarray, high: np.ndarray, overlap: bool):
    """A sphere and a box centre (base frame) that do not touch; with ``overlap``, the
    sphere on a camera's ray through the box, nearer or farther, a little to the side."""
    while True:
        box = rng.uniform(low, high)
        if overlap:
            cam = CAMERAS[rng.integers(2)]
            ray = box + BASE_IN_WORLD - cam.C
            ray /= np.linalg.norm(ray)
            side = np.cross(ray, rng.normal(size=3))
            side /= np.linalg.norm(side)
            along = rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 4.0)
            sphere = box + along * ray + rng.uniform(0.0, 0.6) * side
            if np.any(sphere < low - 1.0) or np.any(sphere > high + 1.0):
                continue
        else:
            sphere = rng.uniform(low, high)
        if box_distance(sphere, box) > TARGETS.sphere_radius + CLEARANCE:
            return sphere, box


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--placements", type=int, default=320)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--overlap", type=float, default=0.4, help="share placed overlapping")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per frame (best kept)")
    parser.add_argument("--json")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    arm = make_arm()
    low, high = region()
    ours, seed = TargetDetector(), SeedTargetDetector()

    rows = []  # per placement: identity ok (ours, seed), errors, visibility
    with World() as world:
        for _ in range(args.placements):
            overlap = bool(rng.uniform() < args.overlap)
            sphere, box = placement(rng, low, high, overlap)
            world.set_time(float(rng.uniform(0, 60)))  # the light level
            world.set_q(rng.uniform(arm.lower, arm.upper))
            world.place_targets(target_base=sphere, box_base=box)
            images = world.render()
            visible = world.visible_fractions()[4:]  # (target, box) x (camera 1, 2)
            row = {"overlap": overlap, "visible": visible}
            for name, detector in (("ours", ours), ("seed", seed)):
                try:
                    estimate = detector.estimate(*images)
                except NoAnswer:  # the seed's code crashes or hangs here: nothing found
                    estimate = TargetEstimate.nothing()
                row[name] = judge(estimate, sphere, box, visible)
            rows.append(row)

    frames = []
    with World() as world:
        for i in range(args.frames):
            world.set_joint_command(task21((i + 1) / 30))
            world.step()
            frames.append(world.render())

    results = {
        "placements": args.placements,
        "overlapping": int(sum(r["overlap"] for r in rows)),
        "accuracy": {name: summarise([r[name] for r in rows]) for name in ("ours", "seed")},
        "ms_per_frame_pair": speed(frames, ours, seed, args.repeat),
        "speed_repeat": args.repeat,
        "frames": args.frames,
        "machine": machine(),
    }
    report(results, rows)
    save_json(args.json, results)


def judge(estimate, sphere: np.ndarray, box: np.ndarray, visible: np.ndarray) -> dict:
    """Identity and errors of one estimate against the truth."""
    found = {"target": estimate.target_base, "box": estimate.box_base}
    true = {"target": sphere, "box": box}
    other = {"target": box, "box": sphere}
    swapped = missed = False
    errors = {}
    for k, name in enumerate(("target", "box")):
        p = found[name]
        if p is None:
            missed |= bool(visible[k].max() >= VISIBLE)
            continue
        errors[name] = float(np.linalg.norm(p - true[name]))
        swapped |= bool(np.linalg.norm(p - other[name]) < errors[name])
    both_views = bool(estimate.target_seen.all())
    return {
        "ok": not (swapped or missed),
        "swapped": swapped,
        "missed": missed,
        "errors": errors,
        "target_both_views": both_views,
    }


def summarise(judged: list[dict]) -> dict:
    """Identity rate and error statistics over the placements."""
    out: dict = {
        "identity": float(np.mean([j["ok"] for j in judged])),
        "swapped": int(sum(j["swapped"] for j in judged)),
        "missed": int(sum(j["missed"] for j in judged)),
    }
    for name in ("target", "box"):
        e = np.array([j["errors"][name] for j in judged if name in j["errors"]])
        out[f"{name}_error_m"] = {
            "found": int(len(e)),
            "median": float(np.median(e)) if len(e) else float("nan"),
            "p95": float(np.percentile(e, 95)) if len(e) else float("nan"),
            "max": float(e.max()) if len(e) else float("nan"),
        }
    both = np.array(
        [
            j["errors"]["target"]
            for j in judged
            if "target" in j["errors"] and j["target_both_views"]
        ]
    )
    out["target_error_both_views_m"] = {
        "found": int(len(both)),
        "median": float(np.median(both)) if len(both) else float("nan"),
        "p95": float(np.percentile(both, 95)) if len(both) else float("nan"),
    }
    return out


def speed(frames: list, ours: TargetDetector, seed: SeedTargetDetector, repeat: int) -> dict:
    """Median and p95 over the frames of ms per frame pair, each the best of ``repeat``.

    Every call gets fresh colour frames (converted beforehand for ``estimate_frames``:
    nothing the detector computes is cached in them). Tracking passes the previous
    frame's estimate, as task 2.2 runs; single frames pass none. The best of a few runs
    of the same call discounts the other programs of a shared machine.
    """

    def timed(run, prepare=lambda images: images) -> np.ndarray:
        times = np.empty(len(frames))
        prev = None
        for i, images in enumerate(frames):
            inputs = [prepare(images) for _ in range(repeat)]
            best = np.inf
            for x in inputs:
                start = time.perf_counter()
                result = run(x, prev)
                best = min(best, time.perf_counter() - start)
            prev = result
            times[i] = best
        return 1e3 * times

    def colour(images):
        return (ColourFrame(images[0]), ColourFrame(images[1]))

    out = {
        "ours_frames_tracking": timed(lambda f, prev: ours.estimate_frames(f, prev), colour),
        "ours_frames_single": timed(lambda f, prev: ours.estimate_frames(f), colour),
        "ours_images_tracking": timed(lambda images, prev: ours.estimate(*images, prev)),
        "ours_images_single": timed(lambda images, prev: ours.estimate(*images)),
        "seed_images": timed(lambda images, prev: _answer(seed, images)),
    }
    return {
        k: {"median": float(np.median(v)), "p95": float(np.percentile(v, 95))}
        for k, v in out.items()
    }


def _answer(seed: SeedTargetDetector, images) -> TargetEstimate | None:
    """The seed's estimate, None where their code has no answer (crash or hang)."""
    try:
        return seed.estimate(*images)
    except NoAnswer:
        return None


def report(results: dict, rows: list[dict]) -> None:
    acc = results["accuracy"]
    table = []
    for name, label in (("ours", "armvision"), ("seed", "seed baseline")):
        a = acc[name]
        table.append(
            [
                label,
                f"{100 * a['identity']:.1f} %",
                a["swapped"],
                a["missed"],
                f"{a['target_error_m']['median']:.4f}",
                f"{a['target_error_m']['p95']:.4f}",
                f"{a['target_error_m']['max']:.3f}",
                f"{a['box_error_m']['median']:.4f}",
                f"{a['box_error_m']['p95']:.4f}",
                f"{a['box_error_m']['max']:.3f}",
            ]
        )
    print_table(
        f"{results['placements']} random placements ({results['overlapping']} placed "
        f"overlapping), single frames; errors in m ({results['machine']})",
        [
            "method",
            "identity (>= 98 %)",
            "swapped",
            "missed",
            "sphere median",
            "sphere p95",
            "sphere max",
            "box median",
            "box p95",
            "box max",
        ],
        table,
    )
    both = acc["ours"]["target_error_both_views_m"]
    print(
        f"\narmvision, sphere seen in both views ({both['found']} placements): "
        f"median {both['median']:.4f} m, p95 {both['p95']:.4f} m"
    )
    ms = results["ms_per_frame_pair"]
    labels = {
        "ours_frames_tracking": "armvision estimate_frames, tracking (the detection cost)",
        "ours_frames_single": "armvision estimate_frames, single frames",
        "ours_images_tracking": "armvision estimate from raw images, tracking",
        "ours_images_single": "armvision estimate from raw images, single frames",
        "seed_images": "seed baseline from raw images",
    }
    print_table(
        f"Speed on {results['frames']} task 2.2 frames rendered beforehand, ms per frame pair, "
        f"best of {results['speed_repeat']} runs per frame (a shared machine: re-measure on "
        "a quiet one)",
        ["what", "median", "p95", "target"],
        [
            [
                label,
                f"{ms[k]['median']:.2f}",
                f"{ms[k]['p95']:.2f}",
                "<= 3" if "frames" in k else "",
            ]
            for k, label in labels.items()
        ],
    )


if __name__ == "__main__":
    main()

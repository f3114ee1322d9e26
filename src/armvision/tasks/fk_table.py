"""Task 3.1: forward kinematics against vision, a table of end-effector positions.

For each configuration the arm is put at q in the simulated world and rendered; the end
effector is then estimated from the two images alone (single frames, no previous
estimate), by armvision (FK of the estimated q) and by the seed team's method (their
red-sphere position from their merge; a configuration their code answers nothing for
is left out and counted), and compared with FK of q.

The default configurations are the ten of the report excerpt's table. Many of their
angles for joints 2 to 4 are +-1.6, just beyond the +-pi/2 limits: the original
simulator clipped them, and so does this task, for FK and rendering alike (the excerpt's
FK column is of the unclipped q, a few cm away).
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from armvision import kinematics
from armvision.io import InputError
from armvision.robot import Arm, make_arm
from armvision.sim import World
from armvision.tasks.base import TaskContext, TaskResult
from armvision.tasks.excerpt import FK_TABLE_EE, FK_TABLE_Q, FK_TABLE_VISION, MEAN_ERROR
from armvision.tasks.seed_about import BASELINE
from armvision.vision.baseline.merge import NoAnswer
from armvision.vision.methods import joint_estimator

Array = np.ndarray

#: ``--configs`` values: the excerpt's ten, or N random ones.
CONFIGS_HELP = "'excerpt' (the report excerpt's 10, default) or 'random:N' (N from 1 to 1000)"
MAX_RANDOM = 1000
#: Random configurations keep every joint at least this far from zero, rad.
MIN_ABS_ANGLE = 0.2
#: Seconds between the configurations' photographs (the light sweeps, the targets move).
SECONDS_APART = 3.0


@dataclass(frozen=True)
class ConfigSpec:
    """Which configurations task 3.1 uses: ``kind`` "excerpt" or "random" and a count."""

    kind: str
    count: int

    def __str__(self) -> str:
        return "excerpt" if self.kind == "excerpt" else f"random:{self.count}"


def parse_configs(text: str | None) -> ConfigSpec:
    """Read a ``--configs`` value.

    Raises
    ------
    InputError
        Anything but ``excerpt`` or ``random:N`` with N a whole number from 1 to 1000.
    """
    if text is None or text.strip() == "excerpt":
        return ConfigSpec("excerpt", len(FK_TABLE_Q))
    match = re.fullmatch(r"\s*random:(\d+)\s*", text)
    if match is None or not 1 <= int(match.group(1)) <= MAX_RANDOM:
        raise InputError(f"--configs must be {CONFIGS_HELP}, got {text!r}")
    return ConfigSpec("random", int(match.group(1)))


def random_configurations(arm: Arm, n: int, rng: np.random.Generator) -> Array:
    """``n`` joint vectors within the limits with every ``|q_i| >= MIN_ABS_ANGLE``, (n, 4)."""
    lower, upper = arm.lower_array, arm.upper_array
    magnitude = rng.uniform(MIN_ABS_ANGLE, np.minimum(-lower, upper), size=(n, 4))
    sign = rng.choice([-1.0, 1.0], size=(n, 4))
    return sign * magnitude


def run_fk_table(ctx: TaskContext) -> TaskResult:
    """Run task 3.1 (see the module docstring)."""
    spec = parse_configs(ctx.options.get("configs"))
    arm = make_arm()
    if spec.kind == "excerpt":
        asked = FK_TABLE_Q.copy()
    else:
        asked = random_configurations(arm, spec.count, ctx.rng)
    used = arm.clip(asked)
    clipped = np.any(np.abs(used - asked) > 1e-12, axis=1)
    ours = joint_estimator("ours", cameras=ctx.estimator_cameras())
    seed = joint_estimator("seed")  # their q1 = 0
    n = len(used)
    ee_fk = kinematics.fk(arm, used)
    ee_ours, ee_seed, q_ours = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 4))
    progress = ctx.progress("3.1", n)
    view = ctx.camera_view()
    with World("colour", targets=True, cameras=ctx.world_cameras()) as world:
        for i, q in enumerate(used):
            world.set_time(i * SECONDS_APART)
            world.set_q(q)
            image1, image2 = view(*world.render())
            estimate = ours.estimate(image1, image2)
            q_ours[i], ee_ours[i] = estimate.q, estimate.ee_base
            try:
                ee_seed[i] = seed.estimate(image1, image2).ee_base
            except NoAnswer:
                ee_seed[i] = np.nan
            progress.update(i + 1)
            if i == 0:
                example = (image1, image2)
    d_ours = np.linalg.norm(ee_ours - ee_fk, axis=1)
    d_seed = np.linalg.norm(ee_seed - ee_fk, axis=1)

    def stats(d: Array) -> dict[str, float]:
        d = d[np.isfinite(d)]
        if not d.size:
            return {"mean": float("nan"), "max": float("nan")}
        return {"mean": float(d.mean()), "max": float(d.max())}

    metrics: dict[str, Any] = {
        "ours": stats(d_ours),
        "seed": stats(d_seed),
        "configs": str(spec),
        "count": n,
        "clipped": int(np.count_nonzero(clipped)),
        "no_answer_frames": {"ours": 0, "seed": int(np.count_nonzero(np.isnan(d_seed)))},
    }
    if spec.kind == "excerpt":
        printed = np.linalg.norm(FK_TABLE_VISION - FK_TABLE_EE, axis=1)
        metrics["excerpt"] = {
            "mean": float(printed.mean()),
            "max": float(printed.max()),
            "reported_mean": MEAN_ERROR,
        }
    markdown = _markdown(asked, used, clipped, ee_fk, ee_ours, ee_seed, d_ours, d_seed, spec)
    return TaskResult(
        name="3.1",
        title="Forward kinematics against vision",
        metrics=metrics,
        tables={"fk_table.md": markdown},
        files={"fk_table.csv": _csv(asked, used, ee_fk, q_ours, ee_ours, ee_seed, d_ours, d_seed)},
        headline={
            "ee_distance_mean_m": {
                "ours": metrics["ours"]["mean"],
                "seed": metrics["seed"]["mean"],
            },
            "ee_distance_max_m": {"ours": metrics["ours"]["max"], "seed": metrics["seed"]["max"]},
            "configs": str(spec),
        },
        description=(
            f"{n} arm configurations ({_describe(spec)}), each rendered by both cameras "
            f"({SECONDS_APART:g} s apart, so the light and the targets differ) and the end "
            f"effector estimated from the two images alone, single frames: armvision's is "
            f"FK of its estimated q, the seed team's is the position of their red sphere. "
            f"Distances "
            f"to FK of q in m. Angles beyond the joint limits (+-pi/2 for joints 2 to 4) "
            f"are clipped, as the original simulator did, for FK and rendering alike."
            f"\n\n{BASELINE['3.1']}"
        ),
        images={"config1_camera1.png": example[0], "config1_camera2.png": example[1]},
    )


def _describe(spec: ConfigSpec) -> str:
    if spec.kind == "excerpt":
        return "the report excerpt's table"
    return f"seeded random, every |q_i| >= {MIN_ABS_ANGLE} rad"


def _markdown(
    asked: Array,
    used: Array,
    clipped: Array,
    ee_fk: Array,
    ee_ours: Array,
    ee_seed: Array,
    d_ours: Array,
    d_seed: Array,
    spec: ConfigSpec,
) -> str:
    # One column per coordinate, so the figures line up.
    xyz = ("x", "y", "z")
    header = (
        ["#"]
        + [f"q{j}" for j in range(1, 5)]
        + [f"FK {a}" for a in xyz]
        + [f"ours {a}" for a in xyz]
        + ["ours dist."]
        + [f"seed {a}" for a in xyz]
        + ["seed dist."]
    )
    lines = [
        f"End effector from FK against vision ({_describe(spec)}): q asked in rad; FK "
        f"of q, ours (armvision's estimate from the images), seed (the seed team's) and "
        f"their distances (dist.) to FK in m.",
        "",
        "| " + " | ".join(header) + " |",
        "|---|" + "---:|" * (len(header) - 1),
    ]

    def cells(values: Array, digits: int) -> list[str]:
        return [f"{v:.{digits}f}" for v in values]

    for i in range(len(used)):
        q = [
            f"{a:.2f}" + ("\\*" if abs(u - a) > 1e-12 else "")
            for a, u in zip(asked[i], used[i], strict=True)
        ]
        row = [str(i + 1), *q, *cells(ee_fk[i], 2), *cells(ee_ours[i], 3)]
        row += [f"{d_ours[i]:.4f}", *cells(ee_seed[i], 2), f"{d_seed[i]:.3f}"]
        lines.append("| " + " | ".join(row) + " |")
    blank = [""] * 10
    # A configuration the seed's code answers nothing for is NaN: left out of its mean, max.
    for name, ours_d, seed_d in (
        ("mean", d_ours.mean(), np.nanmean(d_seed)),
        ("max", d_ours.max(), np.nanmax(d_seed)),
    ):
        row = [f"**{name}**", *blank, f"**{ours_d:.4f}**", "", "", "", f"**{seed_d:.3f}**"]
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    if clipped.any():
        lines.append(
            f"\\* {int(np.count_nonzero(clipped))} of {len(used)} configurations ask for angles "
            "beyond the joint limits (+-pi/2 for joints 2 to 4). They are clipped to the "
            "limits, as the original simulator clipped them: FK and rendering both use the "
            "clipped q (fk_table.csv has it, q1_used..q4_used). The asked angles beyond the "
            "limits are marked with \\*."
        )
        lines.append("")
    if spec.kind == "excerpt":
        printed = np.linalg.norm(FK_TABLE_VISION - FK_TABLE_EE, axis=1)
        lines.append(
            f"The excerpt's own table: mean distance {printed.mean():.2f} m, max "
            f"{printed.max():.2f} m (reported: {MEAN_ERROR} m)."
        )
    return "\n".join(lines) + "\n"


def _csv(
    asked: Array,
    used: Array,
    ee_fk: Array,
    q_ours: Array,
    ee_ours: Array,
    ee_seed: Array,
    d_ours: Array,
    d_seed: Array,
) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    xyz = ("x", "y", "z")
    writer.writerow(
        [f"q{j}" for j in range(1, 5)]
        + [f"q{j}_used" for j in range(1, 5)]
        + [f"ee_fk_{a}" for a in xyz]
        + [f"q{j}_ours" for j in range(1, 5)]
        + [f"ee_ours_{a}" for a in xyz]
        + ["distance_ours"]
        + [f"ee_seed_{a}" for a in xyz]
        + ["distance_seed"]
    )
    for i in range(len(used)):
        row = [*asked[i], *used[i], *ee_fk[i], *q_ours[i], *ee_ours[i], d_ours[i]]
        row += [*ee_seed[i], d_seed[i]]
        writer.writerow(f"{float(v):.9g}" for v in row)
    return buffer.getvalue()

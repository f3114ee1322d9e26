"""armvision sweep against real Ray: on this machine, and on a two-node loopback cluster
whose worker is killed mid-sweep, interrupted with Ctrl-C and resumed."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from ray_helpers import need_ray, sweep_env, workers_running

from armvision.io import to_json
from armvision.sweep import results
from armvision.sweep.plan import Unit, make_spec
from armvision.tasks.runner import run, run_alone

# A real Ray: a local one, and a two-node loopback cluster (about 45 s): the slow tier.
pytestmark = pytest.mark.slow


@pytest.fixture(autouse=True)
def _ray():
    need_ray()


TIMEOUT = 600  # only catches a hang


def sweep(out, *args, address=None, wait=True):
    command = [sys.executable, "-m", "armvision.cli", "sweep", "--out", str(out), *args]
    if address:
        command += ["--address", address]
    process = subprocess.Popen(
        command, env=sweep_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    if not wait:
        return process
    stdout, stderr = process.communicate(timeout=TIMEOUT)
    return process.returncode, stderr


def unit_file(out, task, seed):
    return out / "units" / task / "clean" / f"seed-{seed}.json"


def test_local_sweep_equals_armvision_run(tmp_path):
    # Ray started on this machine; every unit's metrics are those of `armvision run`.
    out = tmp_path / "sweep"
    code, err = sweep(out, "--tasks", "3.1", "--seeds", "2", "--configs", "random:3", "--cpus", "2")
    assert code == 0, err
    assert {p.name for p in out.iterdir()} >= {"report.html", "summary.json", "units.csv"}
    for seed in (0, 1):
        alone = run(
            ["3.1"],
            tmp_path / f"run{seed}",
            seed=seed,
            options={"configs": "random:3"},
            stream=None,
        )
        expected = (tmp_path / f"run{seed}" / "3.1" / "metrics.json").read_text()
        kept = json.loads(unit_file(out, "3.1", seed).read_text())
        assert to_json(kept["metrics"]) + "\n" == expected
        assert kept["result_bytes"] < 4096  # metrics, not images
        assert alone.results[0].metrics == kept["metrics"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["units"] == {"total": 2, "done": 2, "failed": 0}
    assert summary["cluster"]["address"] == "local"
    assert len((out / "units.csv").read_text().splitlines()) == 1 + 2 * 2


def test_worker_killed_mid_sweep_is_retried_and_figures_are_unchanged(tmp_path, ray_cluster):
    out = tmp_path / "sweep"
    args = ["--tasks", "2.1", "--seeds", "3", "--duration", "2"]
    process = sweep(out, *args, address=ray_cluster.address, wait=False)
    killed = None
    deadline = time.monotonic() + TIMEOUT
    while killed is None and process.poll() is None and time.monotonic() < deadline:
        running = workers_running(ray_cluster.worker_session)
        if running:
            killed = running[0]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.05)
    stdout, stderr = process.communicate(timeout=TIMEOUT)
    assert killed is not None, "no unit ran on the second node"
    assert process.returncode == 0, stderr
    records = {s: json.loads(unit_file(out, "2.1", s).read_text()) for s in range(3)}
    assert all(r["pid"] != killed for r in records.values())
    # Every unit's metrics equal the task run alone here; so the figures are those of an
    # uninterrupted sweep.
    spec = make_spec("2.1", 3, duration=2.0)
    reference = {}
    for seed in range(3):
        result = run_alone("2.1", seed=seed, duration=2.0)
        assert to_json(records[seed]["metrics"]) == to_json(result.metrics), seed
        reference[Unit("2.1", seed)] = {**records[seed], "metrics": result.metrics}
    expected = results.summary(spec, reference, {})
    summary = json.loads((out / "summary.json").read_text())
    assert summary["tasks"] == json.loads(to_json(expected["tasks"]))
    assert summary["units"] == {"total": 3, "done": 3, "failed": 0}
    assert summary["cluster"]["nodes"] == 2


def test_ctrl_c_keeps_finished_units_and_a_rerun_runs_only_the_rest(tmp_path, ray_cluster):
    out = tmp_path / "sweep"
    seeds = 6
    args = ["--tasks", "2.1", "--seeds", str(seeds), "--duration", "1"]
    process = sweep(out, *args, address=ray_cluster.address, wait=False)
    deadline = time.monotonic() + TIMEOUT
    while process.poll() is None and time.monotonic() < deadline:
        if any(unit_file(out, "2.1", s).exists() for s in range(seeds)):
            process.send_signal(signal.SIGINT)
            break
        time.sleep(0.05)
    stdout, stderr = process.communicate(timeout=TIMEOUT)
    if process.returncode == 0:
        pytest.skip("the sweep finished before Ctrl-C arrived")  # a very fast machine
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr and "rerun" in stderr, stderr
    files = [unit_file(out, "2.1", s) for s in range(seeds)]
    kept = {f: f.read_bytes() for f in files if f.exists()}
    assert len(kept) >= 1
    code, err = sweep(out, *args, address=ray_cluster.address)
    assert code == 0, err
    assert f"{len(kept)} of {seeds} units already in" in err
    assert f"{seeds - len(kept)} units run, {len(kept)} kept from before" in err
    for path, data in kept.items():
        assert path.read_bytes() == data  # not run again
    summary = json.loads((out / "summary.json").read_text())
    assert summary["units"]["done"] == seeds
    # Nothing missing: a third run needs no Ray at all and writes the same figures.
    code, err = sweep(out, *args, address=ray_cluster.address)
    assert code == 0 and f"{seeds} of {seeds} units already in" in err and "0 units run" in err
    again = json.loads((out / "summary.json").read_text())
    assert again["tasks"] == summary["tasks"]


def test_a_plug_in_runs_in_every_unit_as_armvision_run_runs_it(tmp_path):
    from pathlib import Path

    from armvision.plugins import methods_from_args

    example = Path(__file__).resolve().parents[2] / "examples" / "centroid_joints.py"
    plugin = f"centroids={example}:CentroidJoints"
    out = tmp_path / "sweep"
    code, err = sweep(
        out, "--tasks", "2.1", "--seeds", "1", "--duration", "0.5", "--cpus", "2",
        "--method", plugin,
    )  # fmt: skip
    assert code == 0, err
    kept = json.loads(unit_file(out, "2.1", 0).read_text())
    run(
        ["2.1"],
        tmp_path / "run",
        duration=0.5,
        methods=methods_from_args([plugin]),
        stream=None,
    )
    expected = json.loads((tmp_path / "run" / "2.1" / "metrics.json").read_text())
    assert "centroids" in kept["metrics"]
    assert kept["metrics"] == expected
    summary = json.loads((out / "summary.json").read_text())
    assert "centroids" in summary["methods"]
    table = summary["tasks"]["2.1"]["conditions"]["clean"]
    assert any("centroids" in by_method for by_method in table.values())

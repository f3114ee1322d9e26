"""A real two-node Ray cluster on loopback, started for the sweep tests and stopped after.

Both nodes run ``ray start --block`` in their own process group, so stopping the cluster
(SIGTERM, then SIGKILL to those groups) stops exactly the processes the tests started,
never another Ray on the machine.
"""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
NODE = Path(__file__).with_name("ray_node.py")


def sweep_env():
    """The environment of a process that runs or joins Ray on loopback."""
    path = os.pathsep.join(p for p in (str(SRC), os.environ.get("PYTHONPATH")) if p)
    return {
        **os.environ,
        "PYTHONPATH": path,
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
        "RAY_USAGE_STATS_ENABLED": "0",
    }


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def process_groups_alive(groups):
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) in groups and fields[0] != "Z":
            alive.append(int(entry.name))
    return alive


def workers_running(group, name="ray::run_unit"):
    """PIDs of Ray workers of one node (process group) executing ``name``."""
    found = []
    for pid in process_groups_alive({group}):
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if cmdline.startswith(name.encode()):
            found.append(pid)
    return found


@dataclass
class Cluster:
    address: str
    temp_dir: str
    nodes: list = field(default_factory=list)  # Popen of each `ray start --block`

    @property
    def worker_group(self):
        return self.nodes[1].pid


def _start(cluster, args, log):
    process = subprocess.Popen(
        [sys.executable, str(NODE), "start", *args, "--block", "--disable-usage-stats"],
        env=sweep_env(),
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    cluster.nodes.append(process)
    return process


def _nodes_alive(address):
    code = (
        "import ray, logging; ray.init(address=%r, logging_level=logging.ERROR); "
        "print(sum(1 for n in ray.nodes() if n['Alive']))" % address
    )
    done = subprocess.run(
        [sys.executable, "-c", code], env=sweep_env(), capture_output=True, text=True, timeout=120
    )
    return int(done.stdout.strip().splitlines()[-1]) if done.returncode == 0 else 0


def _stop(cluster):
    groups = {p.pid for p in cluster.nodes}
    for process in reversed(cluster.nodes):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGTERM)
    deadline = time.monotonic() + 15
    while process_groups_alive(groups) and time.monotonic() < deadline:
        time.sleep(0.3)
    for group in groups:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(group, signal.SIGKILL)
    for process in cluster.nodes:
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(timeout=10)


@pytest.fixture(scope="session")
def ray_cluster():
    pytest.importorskip("ray")
    temp = tempfile.mkdtemp(prefix="avray-", dir="/tmp")  # short: Ray's socket paths
    port = free_port()
    cluster = Cluster(f"127.0.0.1:{port}", temp)
    log = open(Path(temp) / "nodes.log", "wb")  # noqa: SIM115 - closed below
    try:
        _start(
            cluster,
            [
                "--head",
                f"--port={port}",
                f"--temp-dir={temp}",
                "--num-cpus=1",
                "--include-dashboard=false",
            ],
            log,
        )
        deadline = time.monotonic() + 120
        while True:
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 1):
                break
            assert time.monotonic() < deadline, "the Ray head did not start"
            assert cluster.nodes[0].poll() is None, "the Ray head exited"
            time.sleep(0.5)
        _start(cluster, [f"--address={cluster.address}", "--num-cpus=1"], log)
        while _nodes_alive(cluster.address) < 2:
            assert time.monotonic() < deadline, "the second Ray node did not join"
            time.sleep(1)
        yield cluster
    finally:
        _stop(cluster)
        log.close()
        assert not process_groups_alive({p.pid for p in cluster.nodes}), "Ray left running"
        subprocess.run(["rm", "-rf", temp], check=False)

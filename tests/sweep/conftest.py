"""A real two-node Ray cluster on loopback, started for the sweep tests and stopped after.

Both nodes run ``ray start --block`` in a session of their own, so stopping the cluster
(SIGTERM to the nodes, then SIGKILL to whatever is left in their sessions) stops exactly
the processes the tests started, never another Ray on the machine.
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
from ray_helpers import free_port, need_ray, processes_of, sweep_env

NODE = Path(__file__).with_name("ray_node.py")


@dataclass
class Cluster:
    address: str
    temp_dir: str
    nodes: list = field(default_factory=list)  # Popen of each `ray start --block`

    @property
    def worker_session(self):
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
        f"import ray, logging; ray.init(address={address!r}, logging_level=logging.ERROR); "
        "print(sum(1 for n in ray.nodes() if n['Alive']))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], env=sweep_env(), capture_output=True, text=True, timeout=120
    )
    return int(done.stdout.strip().splitlines()[-1]) if done.returncode == 0 else 0


def _stop(cluster):
    sessions = {p.pid for p in cluster.nodes}
    for process in reversed(cluster.nodes):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGTERM)
    deadline = time.monotonic() + 15
    while processes_of(sessions) and time.monotonic() < deadline:
        time.sleep(0.3)
    # What is left of the nodes' sessions, workers too, until none is: a killed process
    # takes a moment to go on a busy machine, and a dying raylet may still spawn one.
    deadline = time.monotonic() + 30
    while (left := processes_of(sessions)) and time.monotonic() < deadline:
        for pid in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.2)
    for process in cluster.nodes:
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(timeout=10)


@pytest.fixture(scope="session")
def ray_cluster():
    need_ray()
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
        assert not processes_of({p.pid for p in cluster.nodes}), "Ray left running"
        subprocess.run(["rm", "-rf", temp], check=False)

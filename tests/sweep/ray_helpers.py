"""Helpers of the Ray tests: the environment of a loopback Ray, and its processes."""

import importlib.util
import os
import secrets
import socket
from pathlib import Path

import pytest

#: The test cluster's token: Ray's token authentication on, and independent of the
#: user's ~/.ray/auth_token (which a local ``ray.init`` creates).
TOKEN = secrets.token_hex(32)

SRC = Path(__file__).resolve().parents[2] / "src"


def sweep_env():
    """The environment of a process that runs or joins Ray on loopback."""
    path = os.pathsep.join(p for p in (str(SRC), os.environ.get("PYTHONPATH")) if p)
    return {
        **os.environ,
        "PYTHONPATH": path,
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_AUTH_MODE": "token",
        "RAY_AUTH_TOKEN": TOKEN,
    }


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def processes_of(sessions):
    """Live PIDs of the sessions ``sessions`` (each node's `ray start` leads one; Ray
    puts its workers in process groups of their own, but in that session)."""
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) in sessions and fields[0] != "Z":
            alive.append(int(entry.name))
    return alive


def workers_running(session, name="ray::run_unit"):
    """PIDs of Ray workers of one node (its session) executing ``name``."""
    found = []
    for pid in processes_of({session}):
        try:
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if cmdline.startswith(name.encode()):
            found.append(pid)
    return found


def need_ray():
    """Skip without Ray, unless `make test` (which installs it) says it must be there."""
    if importlib.util.find_spec("ray") is None:
        if os.environ.get("ARMVISION_REQUIRE_RAY"):
            pytest.fail("ray is not installed (pip install -e '.[cluster]')")
        pytest.skip("ray not installed (the cluster extra)")

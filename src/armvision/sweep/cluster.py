"""Run a sweep's units on Ray: on this machine's cores, or on a cluster it joins.

Each missing unit is one Ray task (one CPU) that runs the task alone with
:func:`armvision.tasks.runner.run_alone` and sends back its metrics as JSON text, a few
kilobytes, never images. A unit whose worker process or node dies is retried by Ray
(``max_retries``) wherever there is a free CPU; a unit whose task raises fails and is
reported. Finished units are kept on disk as they arrive (:class:`~armvision.sweep.plan.
UnitStore`), so Ctrl-C or a crash of the driver loses only the units still running.

This is the only armvision module that imports ``ray``, and only inside functions: the
package works without the ``cluster`` extra, and ``armvision sweep`` without it says how
to install it.
"""

from __future__ import annotations

import importlib.util
import ipaddress
import json
import logging
import os
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

from armvision import __version__
from armvision.io import InputError, to_json
from armvision.sweep.plan import CLEAN, SweepSpec, Unit, UnitStore

#: How to get Ray, for the message when it is missing.
INSTALL_HINT = "pip install 'armvision[cluster]' (or: pip install 'ray[client]>=2.40,<3' scipy)"
#: The modules a sweep needs beyond armvision's own dependencies, and their names.
_NEEDS = (("ray", "Ray"), ("scipy", "SciPy"))
#: Times Ray reruns a unit whose worker process or node died.
RETRIES = 3
#: Seconds to wait for a TCP answer from ``--address`` before calling it unreachable.
CONNECT_TIMEOUT_S = 5.0


class SweepInterrupted(Exception):
    """Ctrl-C during a sweep; ``kept`` finished units are on disk."""

    def __init__(self, kept: int, total: int) -> None:
        super().__init__(f"{kept} of {total} units kept")
        self.kept, self.total = kept, total


def run_unit(
    task: str,
    seed: int,
    condition: str,
    duration: float,
    options: dict[str, Any],
    unit_options: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Run one unit (in a Ray worker) and return its title, metrics and cost.

    ``unit_options`` (:meth:`SweepSpec.unit_options`) names the plug-in methods, imported
    here in the worker, and their timeout.

    Returns
    -------
    dict
        ``title``, ``metrics_json`` (the task's ``metrics.json`` text), ``seconds`` (wall
        time of the task), ``node`` (host name) and ``pid`` of the worker.
    """
    from armvision.tasks.runner import run_alone

    if condition != CLEAN:
        options = {**options, "corrupt": condition}
    unit_options = unit_options or {}
    if unit_options.get("plugins"):
        from armvision.plugins import methods_from_args

        options = {
            **options,
            "methods": methods_from_args(unit_options["plugins"]),
            "method_timeout_s": float(unit_options["method_timeout_s"]),
        }
    start = time.perf_counter()
    result = run_alone(task, seed=seed, duration=duration, options=options)
    return {
        "title": result.title,
        "metrics_json": to_json(result.metrics),
        "seconds": time.perf_counter() - start,
        "node": socket.gethostname(),
        "pid": os.getpid(),
    }


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_address(address: str | None) -> None:
    """Refuse an ``--address`` that is malformed or does not answer; changes nothing.

    ``None`` (start Ray here) and ``"auto"`` (a cluster started on this machine with
    ``ray start``; Ray itself finds it) pass; ``host:port`` and ``ray://host:port`` must
    accept a TCP connection within :data:`CONNECT_TIMEOUT_S` and answer in HTTP/2
    (gRPC, as Ray's GCS and client server do), else Ray would retry for minutes.
    """
    if address is None or address == "auto":
        return
    rest = address.removeprefix("ray://")
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise InputError(
            f"--address {address!r}: give auto, HOST:PORT (the head's GCS port, 6379 by "
            f"default) or ray://HOST:PORT (Ray client, 10001 by default)"
        )
    host = host.strip("[]")
    try:
        with socket.create_connection((host, int(port_text)), timeout=CONNECT_TIMEOUT_S) as s:
            speaks_grpc = _answers_http2(s)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise InputError(
            f"cannot reach a Ray cluster at {address}: {reason} (start one with "
            f"'ray start --head', or leave out --address to run on this machine)"
        ) from None
    if not speaks_grpc:
        # Ray would retry it for about 12 minutes (20 tries of 36 s) before giving up.
        raise InputError(
            f"--address {address}: something answers there, but not a Ray cluster (no "
            f"gRPC); give the head's GCS port (6379 by default) or ray://HOST:PORT for the "
            f"Ray client (10001 by default)"
        )


#: The HTTP/2 client connection preface and an empty SETTINGS frame (RFC 9113, 3.4).
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def _answers_http2(connection: socket.socket) -> bool:
    """Whether the peer speaks HTTP/2, as every Ray endpoint does (gRPC: GCS, client).

    A server's first frame must be SETTINGS (type 4): the 4th byte of its answer. An
    HTTP/1 server, a closed connection or silence within :data:`CONNECT_TIMEOUT_S`
    are not Ray.
    """
    connection.settimeout(CONNECT_TIMEOUT_S)
    try:
        connection.sendall(_HTTP2_PREFACE)
        head = b""
        while len(head) < 4:
            chunk = connection.recv(4 - len(head))
            if not chunk:
                return False
            head += chunk
    except OSError:
        return False
    return head[3] == 0x04


def require_ray() -> None:
    """Raise :class:`InputError` with the install command when Ray (or SciPy) is missing.

    SciPy gives the Student-t intervals (:mod:`armvision.sweep.stats`); the cluster extra
    installs both.
    """
    missing = [name for module, name in _NEEDS if importlib.util.find_spec(module) is None]
    if missing:
        raise InputError(
            f"armvision sweep needs {' and '.join(missing)}, which "
            f"{'is' if len(missing) == 1 else 'are'} not installed: {INSTALL_HINT}"
        )


@dataclass(frozen=True)
class ClusterInfo:
    """What the sweep ran on."""

    address: str
    nodes: int
    cpus: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"address": self.address, "nodes": self.nodes, "cpus": self.cpus}


def connect(address: str | None, cpus: int | None = None) -> ClusterInfo:
    """Start Ray on this machine (``address=None``) or join the cluster at ``address``.

    A cluster started here, or one on a loopback address, stays on loopback: Ray is told
    not to resolve 127.0.0.1 to the machine's network address (its
    ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` switch; set before Ray is imported).

    Raises
    ------
    InputError
        Ray is missing, or the cluster cannot be joined.
    """
    require_ray()
    host = (address or "").removeprefix("ray://").rpartition(":")[0].strip("[]")
    if address is None or _is_loopback(host):
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    import ray

    env = {k: os.environ[k] for k in ("MUJOCO_GL",) if k in os.environ}
    settings: dict[str, Any] = {
        "logging_level": logging.ERROR,
        "log_to_driver": False,
        "runtime_env": {"env_vars": env} if env else None,
    }
    try:
        if address is None:
            ray.init(num_cpus=cpus, include_dashboard=False, **settings)
        else:
            ray.init(address=address, **settings)
    except (ConnectionError, RuntimeError, TimeoutError) as error:
        first = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise InputError(
            f"cannot join the Ray cluster at {address}: {first} (check --address, or leave "
            f"it out to run on this machine)"
        ) from None
    resources = ray.cluster_resources()
    nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
    return ClusterInfo(address or "local", nodes, float(resources.get("CPU", 0.0)))


@dataclass
class SweepProgress:
    """A progress line on stderr: units done, failed, running, and the time left."""

    total: int
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    width: int = 30
    _start: float = field(default_factory=time.perf_counter)
    _last: str = ""

    def update(self, done: int, failed: int, running: int, finished_here: int) -> None:
        """Redraw the line (in place on a terminal, else when the percentage changes)."""
        elapsed = time.perf_counter() - self._start
        remaining = self.total - done - failed
        if finished_here and remaining:
            left = f"{_duration(elapsed / finished_here * remaining)} left"
        elif remaining:
            left = "time left: after the first unit"
        else:
            left = f"done in {_duration(elapsed)}"
        filled = self.width * (done + failed) // max(self.total, 1)
        bar = "#" * filled + "." * (self.width - filled)
        counts = f"{done}/{self.total} done, {failed} failed, {running} running"
        tty = self.stream.isatty()
        # Off a terminal (a log file), one line per percent at most.
        step = f"{100 * (done + failed) // max(self.total, 1)} {failed}"
        if not tty and step == self._last and remaining:
            return
        self._last = step
        end = "\r" if tty and remaining else "\n"
        self.stream.write(f"  sweep [{bar}] {counts}; {left}   {end}")
        self.stream.flush()


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


@dataclass
class SweepRun:
    """The units of a sweep after :func:`execute`.

    Attributes
    ----------
    records : dict of Unit to dict
        Every finished unit's record (kept before, or run now).
    failed : dict of Unit to str
        Units whose task raised, or whose worker died more than :data:`RETRIES` times.
    ran : int
        Units run by this call (the rest were on disk).
    cluster : ClusterInfo or None
        None when nothing was missing (Ray not started).
    wall_s : float
        Wall time of the call, s.
    start_s : float
        Of which starting or joining Ray, s.
    """

    records: dict[Unit, dict[str, Any]]
    failed: dict[Unit, str]
    ran: int
    cluster: ClusterInfo | None
    wall_s: float
    start_s: float = 0.0


def execute(
    spec: SweepSpec,
    store: UnitStore,
    *,
    address: str | None = None,
    cpus: int | None = None,
    stream: TextIO | None = sys.stderr,
    on_unit: Callable[[Unit, dict[str, Any]], None] | None = None,
) -> SweepRun:
    """Run every unit of ``spec`` not yet in ``store``, keeping each as it arrives.

    Raises
    ------
    SweepInterrupted
        Ctrl-C; the finished units are kept, the running ones end with the job.
    """
    start = time.perf_counter()
    units = spec.units()
    records: dict[Unit, dict[str, Any]] = {}
    for unit in units:
        record = store.load(unit)
        if record is not None:
            records[unit] = record
    missing = [u for u in units if u not in records]
    failed: dict[Unit, str] = {}
    if stream is not None and records:
        stream.write(f"  {len(records)} of {len(units)} units already in {store.out}\n")
    if not missing:
        return SweepRun(records, failed, 0, None, time.perf_counter() - start)
    info = connect(address, cpus)
    start_s = time.perf_counter() - start
    store.open(spec)
    import ray

    if stream is not None:
        stream.write(
            f"  {len(missing)} units on Ray ({info.address}: {info.nodes} node(s), "
            f"{info.cpus:g} CPUs)\n"
        )
    remote = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=False)(run_unit)
    refs = {
        remote.remote(
            u.task, u.seed, u.condition, spec.duration, dict(spec.options), spec.unit_options()
        ): u
        for u in missing
    }
    progress = SweepProgress(len(units), stream) if stream is not None else None
    pending = list(refs)
    ran = 0
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
            for ref in ready:
                unit = refs[ref]
                try:
                    payload = ray.get(ref)
                except ray.exceptions.RayError as error:
                    failed[unit] = _one_line(error)
                    continue
                record = _record(unit, spec, payload)
                store.save(unit, record)
                records[unit] = record
                ran += 1
                if on_unit is not None:
                    on_unit(unit, record)
            if progress is not None:
                running = min(len(pending), max(int(info.cpus), 1))
                progress.update(len(records), len(failed), running, ran)
    except KeyboardInterrupt:
        # No ray.cancel of the running units: cancelling one that finishes meanwhile
        # crashes Ray's core worker ("Tried to complete task that was not pending",
        # seen in CI). Ending the driver's job below stops them all.
        raise SweepInterrupted(len(records), len(units)) from None
    finally:
        ray.shutdown()
    return SweepRun(records, failed, ran, info, time.perf_counter() - start, start_s)


def _record(unit: Unit, spec: SweepSpec, payload: dict[str, Any]) -> dict[str, Any]:
    text = payload["metrics_json"]
    return {
        "task": unit.task,
        "seed": unit.seed,
        "condition": unit.condition,
        "title": payload["title"],
        **spec.settings(),
        "metrics": json.loads(text),
        "seconds": payload["seconds"],
        "node": payload["node"],
        "pid": payload["pid"],
        "result_bytes": len(text.encode("utf-8")),
        "armvision": __version__,
    }


def _one_line(error: BaseException) -> str:
    cause = getattr(error, "cause", None)
    if cause is not None:
        return f"{type(cause).__name__}: {cause}".splitlines()[0]
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0] if text else ''}"

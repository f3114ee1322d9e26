"""The ``.rrd`` file: the pinned SDK, the options' checks, streamed writing, reading back.

:class:`RecordingFile` queues rows per entity and sends them a chunk at a time
(``send_columns``), writes under a temporary name when asked and puts the file in place
on :meth:`~RecordingFile.close`; :class:`~armvision.rerun_log.RerunLogger` draws with it.
:func:`rows_per_entity` and :func:`read_column` read a recording back (tests, benchmarks).
"""

from __future__ import annotations

import os
import weakref
from pathlib import Path
from types import ModuleType
from typing import Any, Self

import numpy as np

from armvision.io import InputError

Array = np.ndarray

#: The rerun-sdk release armvision records with (``armvision[rerun]`` pins it).
RERUN_VERSION = "0.46.1"
#: How to install it.
INSTALL_HINT = f"pip install 'armvision[rerun]' (or: pip install rerun-sdk=={RERUN_VERSION})"
#: The timeline everything is logged on.
TIMELINE = "sim_time"


class _Rows:
    """Rows of one entity queued for ``send_columns``: times, instance counts, fields."""

    def __init__(self, archetype: Any) -> None:
        self.archetype = archetype
        self.times: list[float] = []
        self.lengths: list[int] = []
        self.fields: dict[str, list[Any]] = {}

    def add(self, t: float, count: int, fields: dict[str, Any]) -> None:
        self.times.append(t)
        self.lengths.append(count)
        for name, value in fields.items():
            self.fields.setdefault(name, []).append(value)

    def flat(self) -> dict[str, Any]:
        """Each field's instances of every row, one after another."""
        out: dict[str, Any] = {}
        for name, rows in self.fields.items():
            if isinstance(rows[0], np.ndarray):
                out[name] = np.concatenate(rows)
            else:
                out[name] = [item for row in rows for item in row]
        return out

    def clear(self) -> None:
        self.times.clear()
        self.lengths.clear()
        self.fields.clear()


def require_rerun() -> ModuleType:
    """The ``rerun`` module, at the pinned version.

    Raises
    ------
    InputError
        rerun-sdk is not installed, or another release is (with how to install the pin).
    """
    try:
        import rerun
    except ImportError:
        raise InputError(
            f"--rerun needs the Rerun SDK, which is not installed: {INSTALL_HINT}"
        ) from None
    version = getattr(rerun, "__version__", "unknown")
    if version != RERUN_VERSION:
        raise InputError(
            f"--rerun needs rerun-sdk {RERUN_VERSION} (the .rrd format changes between "
            f"releases), found {version}: pip install rerun-sdk=={RERUN_VERSION}"
        )
    return rerun


def check_rrd_path(path: str | Path, option: str = "--rerun") -> Path:
    """Refuse a path that is not a writable ``.rrd`` file name (creates nothing)."""
    path = Path(path)
    if path.suffix != ".rrd":
        raise InputError(f"{option} {path}: give a file name ending in .rrd (a Rerun recording)")
    if path.is_dir():
        raise InputError(f"{option} {path}: is a folder; give a file name ending in .rrd")
    parent = path.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: {parent} is not a writable folder")
    return path


def check_recording(path: str | Path, image_every: int = 1) -> Path:
    """Check a ``--rerun`` recording's options before anything starts (creates nothing).

    Returns ``path``; raises :class:`~armvision.io.InputError` for a path that is not a
    writable ``.rrd`` file name (:func:`check_rrd_path`), ``image_every`` below 1
    (``--rerun-image-every``) or no Rerun SDK at the pinned version (:func:`require_rerun`).
    """
    final = check_rrd_path(path)
    if image_every < 1:
        raise InputError(f"--rerun-image-every must be >= 1, got {image_every}")
    require_rerun()
    return final


class RecordingFile:
    """A Rerun recording streamed to an ``.rrd`` file: rows queued, sent a chunk at a time.

    Rows of an entity are queued with :meth:`_row` at the current time ``_t`` and sent by
    :meth:`flush` (one ``send_columns`` chunk per entity); :meth:`_log` sends at once.
    Nothing touches the file until :meth:`_open`.

    Parameters
    ----------
    rr : module
        The ``rerun`` module (:func:`require_rerun`).
    path : path
        The ``.rrd`` file to write (replaced if it exists).
    atomic : bool
        Write under a temporary name beside ``path`` (``.NAME.PID.tmp``) and put the file
        in place, finished, on :meth:`close`; :meth:`abort`, or the process ending without
        a close (a crash), leaves nothing.
    """

    def __init__(self, rr: ModuleType, path: str | Path, *, atomic: bool = False) -> None:
        self.rr = rr
        #: Where the finished recording goes; :attr:`path` is where it is written.
        self.final = Path(path)
        self.path = (
            self.final.with_name(f".{self.final.name}.{os.getpid()}.tmp") if atomic else self.final
        )
        self.atomic = atomic
        self._closed = False
        self._t = 0.0
        self._buffer: dict[str, _Rows] = {}

    def _open(self, application: str) -> None:
        """Start the file (replacing one there) as the recording ``application``."""
        self.path.unlink(missing_ok=True)
        # A process that ends without close() (a crash) leaves no temporary file.
        self._cleanup = (
            weakref.finalize(self, self.path.unlink, missing_ok=True) if self.atomic else None
        )
        self.rec = self.rr.RecordingStream(application)
        self.rec.save(str(self.path))

    def _log(self, entity: str, *archetypes: Any, static: bool = False) -> None:
        self.rec.log(entity, *archetypes, static=static)

    def _row(self, entity: str, archetype: Any, count: int, **fields: Any) -> None:
        """Queue one row of ``entity`` at the current frame's time: ``count`` instances.

        Each field is an array with ``count`` rows, or a list of ``count`` items.
        """
        buffer = self._buffer.get(entity)
        if buffer is None:
            buffer = self._buffer[entity] = _Rows(archetype)
        buffer.add(self._t, count, fields)

    def _scalars(self, entity: str, values: Any) -> None:
        values = np.atleast_1d(np.asarray(values, dtype=float))
        self._row(entity, self.rr.Scalars, len(values), scalars=values)

    def flush(self) -> None:
        """Send the queued rows to the file (one chunk per entity)."""
        rr = self.rr
        for entity, rows in self._buffer.items():
            if not rows.times:
                continue
            self.rec.send_columns(
                entity,
                indexes=[rr.TimeColumn(TIMELINE, duration=np.array(rows.times))],
                columns=rows.archetype.columns(**rows.flat()).partition(rows.lengths),
            )
            rows.clear()
        self.rec.flush()

    def close(self) -> None:
        """Flush everything to the file and finish it (its footer); idempotent."""
        if not self._closed:
            self._closed = True
            self.flush()
            self.rec.disconnect()
            if self._cleanup is not None:
                self._cleanup.detach()
                os.replace(self.path, self.final)

    def abort(self) -> None:
        """Stop and delete the partial recording."""
        self._buffer.clear()
        if self._cleanup is not None:
            self._cleanup.detach()  # closed but not put in place
            self._cleanup = None
        try:
            self.close()
        finally:
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def rows_per_entity(path: str | Path, timeline: str = TIMELINE) -> dict[str, int]:
    """Rows per entity path on ``timeline`` in a recording (read back with the SDK).

    Static rows (the cameras' poses, the series' styles) are not on a timeline and not
    counted. Entity paths are given without their leading ``/``.
    """
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        if chunk.is_static or timeline not in chunk.timeline_names:
            continue
        entity = str(chunk.entity_path).lstrip("/")
        rows[entity] = rows.get(entity, 0) + int(chunk.num_rows)
    return rows


def read_column(path: str | Path, entity: str, column: str) -> tuple[Array, list[Any]]:
    """One component column of an entity: (``sim_time`` of each row, s; the values).

    ``column`` as Rerun names it, e.g. ``"Ellipsoids3D:centers"``; rows without it are
    left out; rows in time order.
    """
    from rerun.chunk import RrdReader

    times: list[float] = []
    values: list[Any] = []
    for chunk in RrdReader(Path(path)).stream().to_chunks():
        if str(chunk.entity_path).lstrip("/") != entity.lstrip("/"):
            continue
        batch = chunk.to_record_batch()
        if column not in batch.schema.names:
            continue
        data = batch.column(column).to_pylist()
        if TIMELINE in batch.schema.names:
            stamps = batch.column(TIMELINE).cast("int64").to_pylist()
        else:
            stamps = [None] * len(data)
        for stamp, value in zip(stamps, data, strict=True):
            if value is None:
                continue
            times.append(float("nan") if stamp is None else stamp * 1e-9)
            values.append(value)
    order = np.argsort(np.array(times), kind="stable")
    return np.array(times)[order], [values[k] for k in order]

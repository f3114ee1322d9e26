"""The run's output folder: checked, held, cleaned, and the report written into it at once.

:func:`check_out` refuses a folder that holds other files than a previous report;
:func:`locked` holds it for one run (a second gets a one-line error); :func:`clean_leftovers`
removes a killed run's temporary files; :func:`write` puts every result and the report
on disk under temporary names and renames them at the end, then :func:`remove_stale`
deletes what the previous report had that the new one has not. The runner
(:mod:`armvision.tasks.runner`) calls them in that order.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import os
import re
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from armvision import __version__
from armvision.io import AtomicWriter, InputError, check_writable_dir
from armvision.plugins import Method
from armvision.report.page import html_page, markdown
from armvision.report.tables import TaskPage
from armvision.tasks import ALL_TASKS
from armvision.tasks.base import TaskContext, TaskResult

#: A file that marks a folder as an armvision report (safe to overwrite).
MARKER = ".armvision-report"
#: The report's own files at the top of the folder (beside the task folders and MARKER).
REPORT_FILES = ("summary.json", "annotated.gif", "report.md", "report.html")
#: Temporary files of ours (AtomicWriter's ``.<name>.<8 random>.tmp``, the writability
#: probe) that a run killed outright leaves behind.
_LEFTOVER = re.compile(r"^\..+\.[a-z0-9_]{8}\.tmp$|^\.armvision-probe-[a-z0-9_]{8}$")


def leftovers(out: Path) -> list[Path]:
    """Our temporary files in ``out`` and its task folders (a killed run's), if any."""
    if not out.is_dir():
        return []
    found = [*out.glob(".*"), *out.glob("*/.*")]
    return sorted(p for p in found if _LEFTOVER.match(p.name) and p.is_file())


def _only_leftovers(entry: Path, left: set[Path]) -> bool:
    if entry.is_dir() and not entry.is_symlink():
        return all(_only_leftovers(sub, left) for sub in entry.iterdir())
    return entry in left


def check_out(out: str | Path, force: bool) -> Path:
    """Refuse an output folder that holds files other than a previous report.

    Temporary files a killed run of ours left (:func:`leftovers`) do not count.
    """
    out = check_writable_dir(out)
    left = set(leftovers(out))
    others = [e for e in out.iterdir() if not _only_leftovers(e, left)] if out.is_dir() else []
    if others and not (out / MARKER).exists() and not force:
        raise InputError(
            f"{out} already holds files that are not an armvision report: choose another "
            f"--out, or add --force to write into it anyway"
        )
    return out


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold ``out`` (created if need be) for one run; another gets :class:`InputError`.

    The lock is the kernel's (``flock`` on the folder), so it ends with the process, a
    killed one too. A folder this created and left empty is removed again.
    """
    try:
        out.mkdir(parents=True)
        created = True
    except FileExistsError:
        created = False
    except OSError as error:
        raise InputError(f"cannot create {out}: {error.strerror} (choose another --out)") from None
    fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(
                f"another armvision run is writing to {out}: wait for it to finish, or "
                f"choose another --out"
            ) from None
        try:
            yield
        finally:
            if created:
                with contextlib.suppress(OSError):
                    out.rmdir()  # only if still empty
    finally:
        os.close(fd)


def clean_leftovers(out: Path) -> None:
    """Delete a killed run's temporary files (call only while holding :func:`locked`)."""
    for path in leftovers(out):
        path.unlink(missing_ok=True)
    for task_dir in out.iterdir() if out.is_dir() else []:
        if task_dir.is_dir() and task_dir.name in ALL_TASKS and not any(task_dir.iterdir()):
            task_dir.rmdir()


def csv_text(series: dict[str, np.ndarray]) -> str:
    """Columns of equal length as CSV text (floats to 9 significant digits)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    names = list(series)
    writer.writerow(names)
    columns = [np.asarray(series[n]) for n in names]
    for row in zip(*columns, strict=True):
        writer.writerow(f"{float(v):.9g}" for v in row)
    return buffer.getvalue()


def summary(results: list[TaskResult], seconds: dict[str, float], ctx: TaskContext) -> dict:
    """Every task's headline figures, for ``summary.json``.

    With plug-in methods, ``plugins`` says for each what it is (kind to factory) and the
    tasks it ran on.
    """
    out = {
        "armvision": __version__,
        "duration_s": ctx.duration,
        "seed": ctx.seed,
        "corruption": ctx.options.get("corrupt"),
        "tasks": {r.name: {"title": r.title, **r.headline} for r in results},
        "wall_time_s": {**seconds, "total": sum(seconds.values())},
    }
    methods: Sequence[Method] = ctx.options.get("methods", ())
    if methods:
        ran = [r.name for r in results]
        out["plugins"] = {
            m.name: {**m.about(), "tasks": [t for t in m.tasks() if t in ran]} for m in methods
        }
    return out


def write(
    results: list[TaskResult], seconds: dict[str, float], out: Path, ctx: TaskContext
) -> None:
    """Put every result and the report on disk at once.

    Everything goes in under temporary names and is renamed at the end: the marker first
    (a run killed half-way through the renames leaves a folder the next run recognises),
    the report last. Then what a previous report here had and this one has not (the
    folders of tasks not run now, an animation) is removed.
    """
    pages = []
    was_report = (out / MARKER).exists()
    with AtomicWriter(out) as writer:
        writer.write_text(
            MARKER, "This folder is an armvision report; armvision run may overwrite it.\n"
        )
        for result in results:
            folder = result.name
            writer.write_json(f"{folder}/metrics.json", result.metrics)
            if result.series:
                writer.write_text(f"{folder}/series.csv", csv_text(result.series))
            shown: dict[str, bytes] = {}
            for name, png in result.figure_png.items():
                writer.write_bytes(f"{folder}/{name}", png)
                shown[name] = png
            for name, text in {**result.tables, **result.files}.items():
                writer.write_text(f"{folder}/{name}", text)
            for name, image in result.images.items():
                writer.write_image(f"{folder}/{name}", image)
            for name, data in result.blobs.items():
                writer.write_bytes(f"{folder}/{name}", data)
            pages.append(
                TaskPage(
                    name=result.name,
                    title=result.title,
                    description=result.description,
                    metrics=result.metrics,
                    tables=result.tables,
                    images=shown,
                    seconds=seconds[result.name],
                )
            )
        run_summary = summary(results, seconds, ctx)
        writer.write_json("summary.json", run_summary)
        # The report leads with the closed loop's animation when it ran (the arm chasing
        # the sphere), else the first task's.
        animated = min(
            (r for r in results if "annotated.gif" in r.blobs),
            key=lambda r: (r.name != "3.2", results.index(r)),
            default=None,
        )
        animation = None
        if animated is not None:
            animation = ("annotated.gif", animated.blobs["annotated.gif"])
            writer.write_bytes("annotated.gif", animation[1])
        writer.write_text(
            "report.md", markdown(pages, run_summary, animation[0] if animation else None)
        )
        writer.write_text("report.html", html_page(pages, run_summary, animation))
    if was_report:
        remove_stale(out, set(writer.committed))


def remove_stale(out: Path, keep: set[Path]) -> None:
    """Delete the report files in ``out`` that are not in ``keep`` (a previous report's).

    Only the report's own: the task folders (``2.1``, ...) and :data:`REPORT_FILES`.
    """
    for entry in list(out.iterdir()):
        if entry.is_dir() and not entry.is_symlink() and entry.name in ALL_TASKS:
            for path in sorted(entry.rglob("*"), reverse=True):  # files before folders
                if path.is_dir() and not path.is_symlink():
                    with contextlib.suppress(OSError):
                        path.rmdir()  # only if empty
                elif path not in keep:
                    path.unlink()
            with contextlib.suppress(OSError):
                entry.rmdir()
        elif entry.name in REPORT_FILES and entry not in keep and not entry.is_dir():
            entry.unlink()

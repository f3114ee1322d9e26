"""What every task is given and what it gives back.

A task is a function ``run(context) -> TaskResult``. It may drive the simulator, the
estimators and the controllers, and it is the only kind of code that reads ground truth.
It writes nothing itself: the runner puts its result on disk (all or nothing).
"""

from __future__ import annotations

import io
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np
from matplotlib.figure import Figure

from armvision.camera import CAMERAS, Camera
from armvision.camera_file import read_cameras
from armvision.corruptions import Condition, PairCorrupter
from armvision.record import BagRecorder
from armvision.rerun_log import RerunLogger

Array = np.ndarray


@dataclass
class Progress:
    """A one-line progress bar on stderr (updated in place on a terminal)."""

    label: str
    total: int
    stream: TextIO = field(default_factory=lambda: sys.stderr)
    width: int = 30
    enabled: bool = True
    _start: float = field(default_factory=time.perf_counter)
    _shown: int = -1

    #: Redraw in place on a terminal (off when several processes share the stream).
    in_place: bool = True

    def update(self, done: int) -> None:
        """Show that ``done`` of ``total`` steps are done."""
        if not self.enabled or self.total <= 0:
            return
        percent = int(100 * done / self.total)
        tty = self.in_place and self.stream.isatty()
        if percent == self._shown or (not tty and percent % 20 and done != self.total):
            return
        self._shown = percent
        filled = self.width * done // self.total
        bar = "#" * filled + "." * (self.width - filled)
        elapsed = time.perf_counter() - self._start
        end = "\r" if tty and done < self.total else "\n"
        self.stream.write(f"  {self.label:<5} [{bar}] {percent:3d}% {elapsed:6.1f} s{end}")
        self.stream.flush()


@dataclass(frozen=True)
class TaskContext:
    """Settings of one run, shared by every task.

    Attributes
    ----------
    duration : float
        Simulated seconds for the tasks that run in time (default 60).
    frame_rate : float
        Hz (30, as the original cameras).
    rng : numpy.random.Generator
        The run's randomness (random configurations and placements), from ``--seed``.
    seed : int
    progress : callable
        ``progress(label, total) -> Progress``.
    options : dict
        Task-specific settings from the command line (e.g. 3.1's ``configs``), and
        ``record`` (a bag path) for the one task the runner records, ``rerun`` (an
        ``.rrd`` path) for the one task it logs to Rerun, ``corrupt`` (a
        :class:`~armvision.corruptions.Condition` name such as ``"jpeg-3"``) when every
        camera image of the run is corrupted (``armvision run --corrupt``); ``cameras``
        (a camera file the world renders with) and ``estimator_cameras`` (one
        armvision's estimators assume), both the nominal cameras when absent.
    """

    duration: float = 60.0
    frame_rate: float = 30.0
    seed: int = 0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    progress: Callable[[str, int], Progress] = lambda label, total: Progress(
        label, total, enabled=False
    )
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        """Number of frames of a timed task."""
        return int(round(self.duration * self.frame_rate))

    @property
    def condition(self) -> Condition | None:
        """The corruption every camera image of the run goes through, or None (clean)."""
        name = self.options.get("corrupt")
        return None if name is None else Condition.parse(str(name))

    def camera_view(self) -> Callable[[Array, Array], tuple[Array, Array]]:
        """What the cameras deliver of each rendered pair: the pair itself, or corrupted.

        Call it once per task (or loop) and pass it every pair in order: each camera
        then has its own corruption stream, seeded by the run's seed.
        """
        condition = self.condition
        if condition is None:
            return lambda image1, image2: (image1, image2)
        return PairCorrupter(condition, self.seed)

    def world_cameras(self) -> tuple[Camera, ...]:
        """The cameras the world renders with (``options["cameras"]``, else nominal)."""
        path = self.options.get("cameras")
        return CAMERAS if path is None else read_cameras(path)

    def estimator_cameras(self) -> tuple[Camera, ...]:
        """The cameras armvision's estimators assume (``options["estimator_cameras"]``)."""
        path = self.options.get("estimator_cameras")
        return CAMERAS if path is None else read_cameras(path)

    def recorder(self) -> BagRecorder | None:
        """A bag recorder when the runner asked this task to record, else None."""
        path = self.options.get("record")
        if path is None:
            return None
        return BagRecorder(path, image_every=int(self.options.get("record_image_every", 1)))

    def rerun_logger(
        self, *, variant: str = "colour", chase: bool = False, clearance: bool = False
    ) -> RerunLogger | None:
        """A Rerun logger when the runner asked this task to log one, else None."""
        path = self.options.get("rerun")
        if path is None:
            return None
        return RerunLogger(
            path,
            variant=variant,
            cameras=self.world_cameras(),
            estimator_cameras=self.estimator_cameras(),
            image_every=int(self.options.get("rerun_image_every", 1)),
            chase=chase,
            clearance=clearance,
        )


@dataclass
class TaskResult:
    """Everything a task produced, for the runner to write and the report to show.

    Attributes
    ----------
    name, title : str
        "2.1", "Joint state estimation".
    metrics : dict
        Written as ``metrics.json``; JSON-ready.
    series : dict of str to ndarray
        Written as ``series.csv``, one column each (equal lengths).
    figures : dict of str to Figure
        File name (``q2.png``) to figure.
    tables : dict of str to str
        File name (``fk_table.md``) to Markdown text; CSV twins may be in ``files``.
    files : dict of str to str
        Other text files (name to content).
    headline : dict
        The few figures ``summary.json`` and the report lead with.
    description : str
        A short plain statement of what was measured and how (Markdown).
    images : dict of str to ndarray
        BGR images to write as PNG (example frames).
    """

    name: str
    title: str
    metrics: dict[str, Any]
    series: dict[str, Array] = field(default_factory=dict)
    figures: dict[str, Figure] = field(default_factory=dict)
    tables: dict[str, str] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)
    headline: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    images: dict[str, Array] = field(default_factory=dict)
    #: The figures as PNG bytes (filled by :meth:`render_figures`, for pickling).
    figure_png: dict[str, bytes] = field(default_factory=dict)
    #: Files already encoded (name to bytes), e.g. ``annotated.gif``.
    blobs: dict[str, bytes] = field(default_factory=dict)

    def render_figures(self) -> TaskResult:
        """Draw every figure to PNG bytes and drop the figure objects (picklable, small)."""
        for name, figure in self.figures.items():
            buffer = io.BytesIO()
            figure.savefig(buffer, format="png")
            self.figure_png[name] = buffer.getvalue()
        self.figures = {}
        return self

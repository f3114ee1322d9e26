"""Files in and out: checked image loading and all-or-nothing writes.

Every result armvision writes goes through :class:`AtomicWriter`: files are written under
temporary names and renamed into place only when all of them are complete, so an error
or an interrupt never leaves a half-written result behind.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np


def _file_mode() -> int:
    """The mode a plain ``open(..., "w")`` would give a new file (0666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


class InputError(ValueError):
    """Bad input from a user: the message says what was wrong and how to fix it."""


def check_image(image: Any, what: str = "image", shape: tuple[int, int] = (800, 800)) -> None:
    """Raise :class:`InputError` unless ``image`` is a ``(H, W, 3) uint8`` BGR array."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"{what} must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputError(f"{what} must have dtype uint8, got {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3:
        raise InputError(
            f"{what} must have 3 colour channels (H, W, 3) in BGR order, got shape {image.shape}"
        )
    if image.shape[:2] != shape:
        raise InputError(
            f"{what} must be {shape[1]} x {shape[0]} pixels (the coursework cameras), "
            f"got {image.shape[1]} x {image.shape[0]}"
        )


def read_image(path: str | Path, shape: tuple[int, int] = (800, 800)) -> np.ndarray:
    """Load a camera image as ``(H, W, 3) uint8`` BGR, checking it is one.

    Raises
    ------
    InputError
        The file is missing, not a regular file, unreadable, not an image, or of the
        wrong size, depth or channels.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder (give the path of a camera image PNG)")
    if not path.exists():
        raise InputError(f"{path}: no such file (give the path of a camera image PNG)")
    if not path.is_file():
        raise InputError(
            f"{path}: not a regular file (a pipe or device; give the path of a camera image PNG)"
        )
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as error:
        reason = error.strerror or str(error)
        raise InputError(f"{path}: cannot read it: {reason}") from error
    try:
        image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    except cv2.error:
        image = None  # a decoder that gave up on broken data: the same answer
    if image is None:
        raise InputError(f"{path}: not a readable image (expected an 800 x 800 colour PNG)")
    if image.ndim == 2:
        raise InputError(f"{path}: a grey-scale image; expected 3 colour channels (BGR)")
    if image.dtype != np.uint8:
        raise InputError(f"{path}: {image.dtype} pixels; expected 8-bit colour")
    if image.shape[2] == 4:
        raise InputError(f"{path}: has an alpha channel; expected 3 colour channels (BGR)")
    check_image(image, str(path), shape)
    return image


def check_writable_dir(path: str | Path) -> Path:
    """Check that ``path`` is, or could be created as, a writable folder; create nothing.

    Raises
    ------
    InputError
        It is a file, or it or its nearest existing parent is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"cannot write to {path}: it is a file (choose a folder for --out)")
    existing = path
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(
            f"cannot write to {path}: {existing} is not a writable folder "
            f"(choose a writable --out directory)"
        )
    return path


def ensure_writable_dir(path: str | Path) -> Path:
    """Create ``path`` if needed and check files can be written in it.

    Raises
    ------
    InputError
        It cannot be created or written (the message says why).
    """
    path = check_writable_dir(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".armvision-probe-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as error:
        reason = error.strerror or str(error)
        raise InputError(
            f"cannot write to {path}: {reason} (choose a writable --out directory)"
        ) from error
    return path


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def to_json(data: Any) -> str:
    """JSON text of ``data``; numpy arrays and scalars become lists and numbers."""
    return json.dumps(data, indent=2, default=_jsonable, allow_nan=False)


class AtomicWriter:
    """Collect files for a directory and put them there all at once.

    Examples
    --------
    >>> import tempfile
    >>> folder = Path(tempfile.mkdtemp())
    >>> with AtomicWriter(folder) as out:
    ...     _ = out.write_text("truth.json", "{}")
    ...     _ = out.write_image("camera1.png", np.zeros((8, 8, 3), np.uint8))
    >>> sorted(p.name for p in folder.iterdir())      # both appear at once, at the end
    ['camera1.png', 'truth.json']
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = ensure_writable_dir(directory)
        self._pending: list[tuple[Path, Path]] = []
        #: The final paths put in place so far, in order.
        self.committed: list[Path] = []

    def _temp(self, name: str) -> tuple[Path, Path]:
        final = self.directory / name
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, temp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
        os.close(fd)
        os.chmod(temp, _file_mode())  # mkstemp makes 0600; results are for everyone
        self._pending.append((Path(temp), final))
        return Path(temp), final

    def write_bytes(self, name: str, data: bytes) -> Path:
        """Stage ``data`` as ``directory/name``; returns the final path."""
        temp, final = self._temp(name)
        temp.write_bytes(data)
        return final

    def write_text(self, name: str, text: str) -> Path:
        """Stage ``text`` (UTF-8) as ``directory/name``."""
        return self.write_bytes(name, text.encode("utf-8"))

    def write_json(self, name: str, data: Any) -> Path:
        """Stage ``data`` as JSON."""
        return self.write_text(name, to_json(data) + "\n")

    def write_image(self, name: str, image: np.ndarray) -> Path:
        """Stage a BGR image as PNG."""
        ok, encoded = cv2.imencode(".png", image)
        if not ok:
            raise OSError(f"could not encode {name} as PNG")
        return self.write_bytes(name, encoded.tobytes())

    def temp_path(self, name: str) -> Path:
        """A temporary path that becomes ``directory/name`` on commit.

        For writers that need a file name, such as matplotlib's ``savefig``.
        """
        return self._temp(name)[0]

    def commit(self) -> None:
        """Rename every staged file into place."""
        for temp, final in self._pending:
            os.replace(temp, final)
            self.committed.append(final)
        self._pending.clear()

    def abort(self) -> None:
        """Delete every staged file."""
        for temp, _ in self._pending:
            temp.unlink(missing_ok=True)
        self._pending.clear()

    def __enter__(self) -> AtomicWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()

"""Write files so that a reader never sees half of one: write to a temporary name, then rename.

The temporary file sits beside the target under a short hidden name (``.p2ag-XXXXXXXX.tmp.EXT``,
whatever the length of the target's name), is flushed to disk (``fsync``) before the rename and
is created with mode 0644. A failure (a full disk, a target that is a folder) removes the
temporary file and raises an ``OSError`` that names the target file.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from p2ag.jsontypes import JsonValue

TMP_PREFIX = ".p2ag-"
TMP_SUFFIX = ".tmp"
FILE_MODE = 0o644


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is flushed and renamed onto ``path``."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.is_dir():
            raise IsADirectoryError(21, "is a folder, cannot be replaced by a file", str(path))
        # short whatever the target's name; the target's extension kept for writers that look at it
        fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=TMP_SUFFIX + path.suffix[:16], dir=path.parent)
        os.fchmod(fd, FILE_MODE)
        os.close(fd)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        _fsync(tmp_path)
        os.replace(tmp_path, path)
    except OSError as exc:  # ENOSPC, EISDIR, EACCES...: name the file the user asked for
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def dumps_strict(data: JsonValue, indent: int | None = 2) -> str:
    """JSON text of ``data``; NaN and infinities are refused (``ValueError``): strict readers reject them."""
    return json.dumps(data, indent=indent, allow_nan=False) + "\n"


def write_json(path: str | Path, data: JsonValue, indent: int | None = 2) -> None:
    try:
        text = dumps_strict(data, indent)  # before the temporary file exists: a NaN leaves nothing
    except ValueError as exc:
        raise ValueError(f"{path}: refusing to write non-finite numbers ({exc})") from None
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_image(path: str | Path, image: np.ndarray) -> None:
    """Write an RGB uint8 (H, W, 3), a grey image, or a uint16 (H, W) array as PNG/JPEG."""
    arr = np.asarray(image)
    if arr.ndim == 3 and arr.shape[2] == 3:
        arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    path = Path(path)
    ok, buf = cv2.imencode(path.suffix or ".png", arr)
    if not ok:
        raise OSError(f"{path}: could not encode image")
    with atomic_path(path) as tmp:
        tmp.write_bytes(buf.tobytes())


class AtomicOutput:
    """Base of writers that build their output under a temporary name: as a context manager,
    :meth:`close` (rename into place) on success, :meth:`abort` (remove) on an exception."""

    def close(self) -> None:
        raise NotImplementedError

    def abort(self) -> None:
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

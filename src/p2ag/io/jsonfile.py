"""Read a JSON file the user gave us: every fault is one InputError naming the file.

The reader is strict, so that the stages can trust what they get:

- nesting deeper than :data:`MAX_DEPTH` is refused (before parsing: no RecursionError);
- integers longer than :data:`MAX_INT_DIGITS` digits are refused (no OverflowError later);
- ``NaN``, ``Infinity`` and numbers that overflow to infinity (``1e400``) are refused;
- files larger than :data:`MAX_BYTES` are refused, and so is anything that is not a regular file.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from pathlib import Path

from p2ag.errors import InputError
from p2ag.jsontypes import JsonValue

MAX_DEPTH = 64
MAX_INT_DIGITS = 30
MAX_BYTES = 2 << 30  # 2 GiB: far above any COCO file we read


class _Refused(ValueError):
    pass


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise _Refused(f"integer with {len(text.lstrip('-'))} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _parse_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _Refused(f"number {text[:20]} is out of range")
    return value


def _parse_constant(name: str) -> float:
    raise _Refused(f"{name} is not a number JSON allows")


_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)


def nesting_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` in JSON ``text`` (brackets inside strings do not count)."""
    import numpy as np

    b = np.frombuffer(_STRING.sub("", text).encode("utf-8", "replace"), dtype=np.uint8)
    step = ((b == 91) | (b == 123)).astype(np.int64) - ((b == 93) | (b == 125))
    return int(np.cumsum(step).max()) if step.size else 0


def _depth_exceeds(text: str, limit: int) -> bool:
    # fast path: a file with few brackets cannot be deep
    if text.count("[") + text.count("{") <= limit:
        return False
    return nesting_depth(text) > limit


def check_regular_file(path: Path, missing: str = "file not found", what: str = "file") -> os.stat_result:
    """``stat`` of ``path`` when it is a regular file (symlinks followed); else one InputError.

    Dangling or looping symlinks, folders, FIFOs and devices are reported, not skipped: a FIFO
    or ``/dev/zero`` would block or never end.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if os.path.islink(path):
            raise InputError(f"{what} is a dangling symbolic link", path) from None
        raise InputError(missing, path) from None
    except OSError as exc:  # ELOOP (looping symlink), EACCES, ENAMETOOLONG, ...
        raise InputError(f"{what} cannot be read ({exc.strerror or exc})", path) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{what} is a folder, not a file", path)
    if not stat.S_ISREG(st.st_mode):
        kind = "FIFO" if stat.S_ISFIFO(st.st_mode) else "device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else "socket or special file"
        raise InputError(f"{what} is a {kind}, not a regular file", path)
    return st


def loads_strict(text: str, source: str | Path | None = None) -> JsonValue:
    """Parse JSON text with the limits of this module; faults are InputErrors naming ``source``."""
    if _depth_exceeds(text, MAX_DEPTH):
        raise InputError(f"not valid JSON: nested deeper than {MAX_DEPTH} levels", source)
    try:
        return json.loads(text, parse_int=_parse_int, parse_float=_parse_float, parse_constant=_parse_constant)
    except _Refused as exc:
        raise InputError(f"not valid JSON: {exc}", source) from None
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON (JSONDecodeError: line {exc.lineno})", source) from None
    except (ValueError, RecursionError) as exc:  # e.g. int(): too many digits
        raise InputError(f"not valid JSON ({exc.__class__.__name__})", source) from None


def read_json(path: str | Path, missing: str = "file not found") -> JsonValue:
    """Parse ``path``; ``missing`` is the fault reported when the file does not exist."""
    path = Path(path)
    st = check_regular_file(path, missing)
    if st.st_size > MAX_BYTES:
        raise InputError(f"file is {st.st_size} bytes, more than the {MAX_BYTES} a JSON input may have", path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("not valid JSON (UnicodeDecodeError: not UTF-8 text)", path) from None
    except OSError as exc:
        raise InputError(f"cannot be read ({exc.strerror or exc})", path) from None
    return loads_strict(text, path)

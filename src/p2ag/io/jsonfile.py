"""Read a JSON file the user gave us: every fault is one InputError naming the file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from p2ag.errors import InputError


def read_json(path: str | Path, missing: str = "file not found") -> Any:
    """Parse ``path``; ``missing`` is the fault reported when the file does not exist."""
    path = Path(path)
    if not path.is_file():
        raise InputError(missing, path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"not valid JSON ({exc.__class__.__name__}: line {getattr(exc, 'lineno', '?')})", path) from None
    except OSError as exc:
        raise InputError(f"cannot be read ({exc.strerror or exc})", path) from None

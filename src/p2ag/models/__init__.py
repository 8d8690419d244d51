"""The shipped trained models, as package data of ``p2ag`` (an installed wheel carries them).

Find a file with :func:`shipped_path`; :data:`MODELS_DIR` is the folder they sit in. Each model has a
model card beside it (``*.md``). Nothing here is downloaded: the files travel inside the package.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

#: The folder of the shipped models, found through importlib.resources (works from a wheel or a checkout).
MODELS_DIR: Path = Path(str(files(__name__)))

#: File suffixes that are models (the rest of the folder is model cards and this module).
MODEL_SUFFIXES = (".onnx", ".npz", ".json")


def shipped_path(name: str) -> Path:
    """Path of the shipped file ``name`` (it may not exist; callers check and say so)."""
    return MODELS_DIR / name


def shipped_models() -> list[Path]:
    """Every shipped model file, sorted by name."""
    return sorted(p for p in MODELS_DIR.iterdir() if p.is_file() and p.suffix in MODEL_SUFFIXES)

"""The project's fixed validation split of the Laboro photos.

The official Laboro test split is not available, so every model and every report uses one
split of ``laboro-tomato/train`` (the full-size greenhouse photos): an image is in ``val``
when the SHA-1 of its file name (without folder) is 0 modulo 5, about 20% of the photos.
``extra-640`` photos are never in ``val`` (they are stretched copies of other shots and are
used only for training).
"""

from __future__ import annotations

import hashlib
from pathlib import PurePath


def laboro_split(file_name: str, val_mod: int = 5) -> str:
    """``"val"`` or ``"train"`` for a photo of laboro-tomato/train, by its file name."""
    name = PurePath(file_name).name
    h = int(hashlib.sha1(name.encode("utf-8")).hexdigest(), 16)
    return "val" if h % val_mod == 0 else "train"

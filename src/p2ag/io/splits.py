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


def okng_split(file_name: str, val_mod: int = 5) -> str:
    """``"val"`` or ``"train"`` for a photo of tomato-ok-ng/train, by its file name.

    The same SHA-1 rule as :func:`laboro_split`, applied to the photo's *group*: the file stem
    without a trailing ``_<digits>``.  tomato-ok-ng holds 231 byte-identical copies named
    ``IMG_8664.jpg`` / ``IMG_8664_1.jpg``; grouping keeps each copy on the same side.
    """
    import re

    stem = PurePath(file_name).stem
    group = re.sub(r"(\d)_\d+$", r"\1", stem)  # IMG_8664_1 -> IMG_8664; IMG_8664 stays
    h = int(hashlib.sha1(group.encode("utf-8")).hexdigest(), 16)
    return "val" if h % val_mod == 0 else "train"

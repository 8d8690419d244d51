"""The segmenter interface: an RGB image in, tomato instances out."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from p2ag.types import Instances


@runtime_checkable
class Segmenter(Protocol):
    """Anything with ``name`` and ``segment(rgb) -> Instances`` is a segmenter.

    ``rgb`` is uint8 (H, W, 3); the returned masks are (N, H, W) at the image's size.
    """

    name: str

    def segment(self, rgb: np.ndarray) -> Instances: ...

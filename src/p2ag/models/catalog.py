"""What ``p2ag models`` lists: every shipped model with its size, sha256 and model card.

A model's card is ``STEM.md`` beside it, or else the card of its family, ``FAMILY_MODEL_CARD.md``
(the family is the name up to the first ``_``: ``ripeness_lr.npz`` -> ``ripeness_MODEL_CARD.md``).
A quantized copy (``STEM_int8``) shares the card of its float model (``yolact_tomato_int8.onnx`` ->
``yolact_tomato.md``, which has a section on it).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from p2ag.models import shipped_models


@dataclass(frozen=True)
class ModelInfo:
    """One shipped model file."""

    name: str
    path: Path
    size_bytes: int
    sha256: str
    card: Path | None  # its model card (None: no card ships with it)
    title: str | None  # the card's first heading

    def to_json(self) -> dict[str, object]:
        return {"name": self.name, "path": str(self.path), "bytes": self.size_bytes, "sha256": self.sha256,
                "card": None if self.card is None else str(self.card), "title": self.title}


def sha256_of(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


#: the stem suffix of a quantized copy of a shipped model
QUANTIZED_SUFFIX = "_int8"


def model_card(model: Path) -> Path | None:
    """The model card of ``model`` (see the module documentation), or None."""
    own = model.with_suffix(".md")
    if own.is_file():
        return own
    if model.stem.endswith(QUANTIZED_SUFFIX):
        float_card = model.with_name(model.stem[: -len(QUANTIZED_SUFFIX)] + ".md")
        if float_card.is_file():
            return float_card
    family = model.parent / f"{model.stem.split('_', 1)[0]}_MODEL_CARD.md"
    return family if family.is_file() else None


def card_title(card: Path) -> str | None:
    """The first Markdown heading of a card, without the ``#`` and backticks."""
    for line in card.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip().replace("`", "") or None
    return None


def installed_models() -> list[ModelInfo]:
    """Every shipped model of the installed package, sorted by name."""
    out = []
    for p in shipped_models():
        card = model_card(p)
        out.append(ModelInfo(p.name, p, p.stat().st_size, sha256_of(p), card, None if card is None else card_title(card)))
    return out

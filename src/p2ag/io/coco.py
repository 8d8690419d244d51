"""COCO annotation files, and the mapping from a dataset's class names to p2ag's ripeness labels.

One mapping is used by every command that reads annotated photos (``p2ag train classifier``,
``p2ag eval classification``, ``p2ag eval segmentation``), so that "ripe" means the same thing
everywhere.  A dataset category name is mapped, in this order:

1. by the ``--class-map`` JSON file when one is given: ``{"dataset name": "ripe" | "half_ripe" |
   "unripe" | "rotten" | null}`` (``null``: skip annotations of that class, and count them);
2. by the built-in rules:

   - p2ag's own labels map to themselves (``ripe``, ``half_ripe``, ``unripe``, ``rotten``; the
     simulator writes these);
   - Laboro Tomato: ``*_fully_ripened`` -> ripe, ``*_half_ripened`` -> half_ripe,
     ``*_green`` -> unripe (``b_`` normal size and ``l_`` cherry alike);
   - ``red`` -> ripe, ``green`` -> unripe;
   - only when the caller asks (``ok_ng=True``, CLI ``--ok-ng``), for the tomato-ok-ng set of
     picked fruit: ``OK`` -> ripe (sound), ``NG`` -> rotten (damaged).

A category that is used by an annotation and maps nowhere is an :class:`InputError` that
lists the names found.  Unused categories are ignored.

Typical use::

    ds = CocoDataset.load("annotations.json", class_map=load_class_map("map.json"))
    for img in ds.images:
        for ann in ds.annotations(img.id):          # only the mapped (non-null) ones
            mask = ds.mask(ann)                     # bool (H, W), or None when box only
            ann.label, ann.bbox_xyxy                # "ripe"..., float32 (4,) x2/y2 exclusive

Masks are decoded with pycocotools (polygons, RLE and uncompressed RLE).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from p2ag import LABELS
from p2ag.errors import InputError
from p2ag.io.jsonfile import read_json
from p2ag.jsontypes import JsonValue

OK_NG_MAP: dict[str, str] = {"OK": "ripe", "NG": "rotten"}
"""The tomato-ok-ng mapping, applied only when asked for (sound fruit -> ripe, damaged -> rotten)."""

_EXACT_MAP: dict[str, str] = {**{lab: lab for lab in LABELS}, "red": "ripe", "green": "unripe"}
_SUFFIX_MAP: tuple[tuple[str, str], ...] = (
    ("_fully_ripened", "ripe"),
    ("_half_ripened", "half_ripe"),
    ("_green", "unripe"),
)

_UNMAPPED = object()


def builtin_label(name: str, ok_ng: bool = False) -> str | None | object:
    """The built-in label of a dataset class name, or the private sentinel ``_UNMAPPED``."""
    if name in _EXACT_MAP:
        return _EXACT_MAP[name]
    low = name.lower()
    if low in _EXACT_MAP:
        return _EXACT_MAP[low]
    for suffix, label in _SUFFIX_MAP:
        if low.endswith(suffix):
            return label
    if ok_ng and name.upper() in OK_NG_MAP:
        return OK_NG_MAP[name.upper()]
    return _UNMAPPED


def map_category(name: str, class_map: Mapping[str, str | None] | None = None, ok_ng: bool = False) -> str | None:
    """Map one dataset class name to a label of :data:`p2ag.LABELS`, or ``None`` (skip).

    Raises ``KeyError`` when the name maps nowhere (callers turn that into an InputError that
    lists all names; see :meth:`CocoDataset.load`).
    """
    if class_map is not None and name in class_map:
        return class_map[name]
    label = builtin_label(name, ok_ng=ok_ng)
    if label is _UNMAPPED:
        raise KeyError(name)
    return label  # type: ignore[return-value]


def load_class_map(path: str | Path | None) -> dict[str, str | None] | None:
    """Read a ``--class-map`` JSON file ``{"dataset name": "ripe"|"half_ripe"|"unripe"|"rotten"|null}``."""
    if path is None:
        return None
    path = Path(path)
    data = read_json(path, missing="class-map file not found")
    if not isinstance(data, dict) or not data:
        raise InputError('a class map must be a non-empty JSON object {"dataset name": "ripe"|"half_ripe"|"unripe"|"rotten"|null}', path)
    out: dict[str, str | None] = {}
    for key, value in data.items():
        if value is not None and value not in LABELS:
            raise InputError(f'class "{key}" maps to {value!r}; allowed: {", ".join(LABELS)} or null', path)
        out[str(key)] = value
    return out


MAX_COORD = 1e6
"""Largest absolute polygon or box coordinate accepted (pixels); beyond it pycocotools misbehaves."""


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _finite_numbers(values: Any, limit: float = MAX_COORD) -> bool:
    if not isinstance(values, list):
        return False
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not abs(v) <= limit:  # NaN fails too
            return False
    return True


def rle_string_counts(counts: str) -> list[int]:
    """The run lengths of a compressed COCO RLE string (pycocotools' ``rleFrString``, in Python)."""
    out: list[int] = []
    p, n = 0, len(counts)
    while p < n:
        x, k, more = 0, 0, True
        while more:
            if p >= n or k > 12:
                raise ValueError("truncated RLE string")
            c = ord(counts[p]) - 48
            if not 0 <= c < 64:
                raise ValueError("bad character in RLE string")
            x |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p += 1
            k += 1
            if not more and (c & 0x10):
                x |= -1 << (5 * k)
        if len(out) > 2:
            x += out[-2]
        out.append(x)
    return out


def check_segmentation(seg: JsonValue, height: int, width: int) -> str | None:
    """What is wrong with a COCO segmentation of an image of ``height`` x ``width``, or None.

    Polygons: lists of an even number of finite coordinates, none further than twice the
    image's longer side from its origin. RLE: ``size`` equal to the image's, ``counts`` non-negative run lengths
    (a list, or the compressed string) adding up to height x width.
    """
    if seg is None or seg == []:
        return None
    if isinstance(seg, list):
        limit = 2.0 * max(height, width) + 16
        for poly in seg:
            if not _finite_numbers(poly, limit):
                return f"a polygon that is not a list of finite coordinates within the image (|x| <= {limit:g})"
            if len(poly) % 2:
                return "a polygon with an odd number of coordinates"
        return None
    if isinstance(seg, dict):
        size, counts = seg.get("size"), seg.get("counts")
        if not (isinstance(size, list) and len(size) == 2 and all(_is_int(v) for v in size)):
            return "an RLE without an integer 'size' [height, width]"
        if list(size) != [height, width]:
            return f"an RLE of size {size}, but the image is [{height}, {width}]"
        if isinstance(counts, str):
            try:
                runs = rle_string_counts(counts)
            except ValueError as exc:
                return f"an RLE string that cannot be decoded ({exc})"
        elif isinstance(counts, list) and all(_is_int(v) for v in counts):
            runs = counts
        else:
            return "an RLE whose 'counts' is neither a string nor a list of integers"
        if any(r < 0 for r in runs) or sum(runs) != height * width:
            return f"an RLE whose runs do not add up to the image's {height * width} pixels"
        return None
    return "a segmentation that is neither polygons nor RLE"


def check_coco(data: JsonValue, path: str | Path) -> None:
    """Check the structure of a COCO annotation dict; every fault is one InputError naming ``path``.

    Checked: the three lists; integer ids (no duplicates among images and categories); image
    file names and positive integer sizes; every annotation's image and category exist; ``bbox``
    four finite numbers with non-negative size; segmentations (see :func:`check_segmentation`).
    """
    if not isinstance(data, dict) or not all(isinstance(data.get(k), list) for k in ("images", "annotations", "categories")):
        raise InputError('not a COCO annotation file (needs lists "images", "annotations" and "categories")', path)
    cats: set[int] = set()
    for i, c in enumerate(data["categories"]):
        if not isinstance(c, dict) or not _is_int(c.get("id")) or not isinstance(c.get("name"), str):
            raise InputError(f"categories[{i}] needs an integer 'id' and a string 'name'", path)
        if c["id"] in cats:
            raise InputError(f"category id {c['id']} appears twice", path)
        cats.add(c["id"])
    sizes: dict[int, tuple[int, int]] = {}
    for i, im in enumerate(data["images"]):
        if not isinstance(im, dict) or not _is_int(im.get("id")) or not isinstance(im.get("file_name"), str) \
                or not _is_int(im.get("width")) or not _is_int(im.get("height")):
            raise InputError(f"images[{i}] needs an integer 'id', a string 'file_name' and integer 'width' and 'height'", path)
        if not (0 < im["width"] <= 1 << 20 and 0 < im["height"] <= 1 << 20):
            raise InputError(f"images[{i}] ({im['file_name']}) has size {im['width']}x{im['height']}", path)
        if im["id"] in sizes:
            raise InputError(f"image id {im['id']} appears twice", path)
        sizes[im["id"]] = (im["height"], im["width"])
    for i, a in enumerate(data["annotations"]):
        if not isinstance(a, dict) or not _is_int(a.get("image_id")) or not _is_int(a.get("category_id")):
            raise InputError(f"annotations[{i}] needs an integer 'image_id' and 'category_id'", path)
        if "id" in a and not _is_int(a["id"]):
            raise InputError(f"annotations[{i}] has a non-integer id {a['id']!r}", path)
        if a["category_id"] not in cats:
            raise InputError(f"annotations[{i}] has category_id {a['category_id']}, which is not in 'categories'", path)
        if a["image_id"] not in sizes:
            raise InputError(f"annotations[{i}] refers to image_id {a['image_id']}, which is not in 'images'", path)
        bbox = a.get("bbox")
        if bbox is not None and not (_finite_numbers(bbox) and len(bbox) == 4 and bbox[2] >= 0 and bbox[3] >= 0):
            raise InputError(f"annotations[{i}] has a bad bbox (needs [x, y, w, h], finite, w and h >= 0)", path)
        if a.get("iscrowd", 0) not in (0, 1, None, False, True):
            raise InputError(f"annotations[{i}] has iscrowd {a['iscrowd']!r} (0 or 1)", path)
        if "area" in a and a["area"] is not None and not _finite_numbers([a["area"]], float("inf")):
            raise InputError(f"annotations[{i}] has a non-finite area", path)
        fault = check_segmentation(a.get("segmentation"), *sizes[a["image_id"]])
        if fault:
            raise InputError(f"annotations[{i}] has {fault}", path)


@dataclass(frozen=True)
class CocoImage:
    id: int
    file_name: str
    width: int
    height: int


@dataclass
class CocoAnnotation:
    """One annotation whose class maps to a ripeness label."""

    id: int
    image_id: int
    category: str  # the dataset's class name
    label: str  # one of p2ag.LABELS
    bbox_xyxy: np.ndarray  # float32 (4,), x2/y2 exclusive
    segmentation: JsonValue = None  # raw COCO segmentation (polygons or RLE), or None
    iscrowd: int = 0

    @property
    def has_mask(self) -> bool:
        seg = self.segmentation
        if seg is None:
            return False
        if isinstance(seg, list):
            return any(isinstance(p, list) and len(p) >= 6 for p in seg)
        return isinstance(seg, dict) and "counts" in seg


def decode_segmentation(segmentation: JsonValue, height: int, width: int) -> np.ndarray:
    """A COCO segmentation (polygon list, RLE or uncompressed RLE) as a bool (H, W) mask."""
    from pycocotools import mask as mask_utils

    if isinstance(segmentation, list):
        polys = [p for p in segmentation if isinstance(p, list) and len(p) >= 6]
        if not polys:
            return np.zeros((height, width), bool)
        rles = mask_utils.frPyObjects([[float(v) for v in p] for p in polys], height, width)
        rle = mask_utils.merge(rles)
    elif isinstance(segmentation, dict) and "counts" in segmentation:
        rle = segmentation
        if isinstance(rle["counts"], list):
            rle = mask_utils.frPyObjects(rle, height, width)
        elif isinstance(rle["counts"], str):
            rle = {"size": rle["size"], "counts": rle["counts"].encode("ascii")}
    else:
        raise ValueError("unknown segmentation format")
    m = mask_utils.decode(rle)
    if m.ndim == 3:
        m = m.any(axis=2)
    return m.astype(bool)


@dataclass
class CocoDataset:
    """A checked COCO file with every used category mapped to a ripeness label."""

    path: Path
    images: list[CocoImage]
    category_names: dict[int, str]
    category_labels: dict[int, str | None]
    info: dict = field(default_factory=dict)
    skipped: int = 0  # annotations whose class maps to null
    skipped_by_category: dict[str, int] = field(default_factory=dict)
    _by_image: dict[int, list[CocoAnnotation]] = field(default_factory=dict, repr=False)

    # ------------------------------------------------------------------ reading
    @classmethod
    def load(cls, path: str | Path, class_map: Mapping[str, str | None] | None = None, ok_ng: bool = False) -> "CocoDataset":
        """Read and check ``path``; every fault is an InputError naming the file."""
        path = Path(path)
        data = read_json(path, missing="annotation file not found")
        check_coco(data, path)

        category_names: dict[int, str] = {}
        for i, c in enumerate(data["categories"]):
            if not isinstance(c, dict) or "id" not in c or not isinstance(c.get("name"), str):
                raise InputError(f"categories[{i}] needs an 'id' and a string 'name'", path)
            category_names[int(c["id"])] = c["name"]

        images: list[CocoImage] = []
        image_ids: set[int] = set()
        for i, im in enumerate(data["images"]):
            try:
                img = CocoImage(int(im["id"]), str(im["file_name"]), int(im["width"]), int(im["height"]))
            except (KeyError, TypeError, ValueError):
                raise InputError(f"images[{i}] needs 'id', 'file_name', 'width' and 'height'", path) from None
            if img.width <= 0 or img.height <= 0:
                raise InputError(f"images[{i}] ({img.file_name}) has size {img.width}x{img.height}", path)
            if img.id in image_ids:
                raise InputError(f"image id {img.id} appears twice", path)
            image_ids.add(img.id)
            images.append(img)

        used: set[int] = set()
        for i, a in enumerate(data["annotations"]):
            if not isinstance(a, dict) or "category_id" not in a or "image_id" not in a:
                raise InputError(f"annotations[{i}] needs 'image_id' and 'category_id'", path)
            cid = int(a["category_id"])
            if cid not in category_names:
                raise InputError(f"annotations[{i}] has category_id {cid}, which is not in 'categories'", path)
            if int(a["image_id"]) not in image_ids:
                raise InputError(f"annotations[{i}] refers to image_id {a['image_id']}, which is not in 'images'", path)
            used.add(cid)

        category_labels: dict[int, str | None] = {}
        unmapped: list[str] = []
        for cid in sorted(used):
            name = category_names[cid]
            try:
                category_labels[cid] = map_category(name, class_map, ok_ng)
            except KeyError:
                unmapped.append(name)
        if unmapped:
            found = ", ".join(sorted({category_names[c] for c in used}))
            hint = " (for tomato-ok-ng use `ok_ng`)" if any(n.upper() in OK_NG_MAP for n in unmapped) else ""
            raise InputError(
                f"class name(s) {', '.join(sorted(unmapped))} map to no ripeness label; names found: {found}; "
                f'give `class_map` FILE.json {{"name": "ripe"|"half_ripe"|"unripe"|"rotten"|null}}{hint}',
                path, mentions=("class_map", "ok_ng"),
            )

        ds = cls(path, images, category_names, category_labels, info=data.get("info") or {})
        sizes = {img.id: (img.width, img.height) for img in images}
        for i, a in enumerate(data["annotations"]):
            cid = int(a["category_id"])
            label = category_labels[cid]
            if label is None:
                ds.skipped += 1
                name = category_names[cid]
                ds.skipped_by_category[name] = ds.skipped_by_category.get(name, 0) + 1
                continue
            bbox = a.get("bbox")
            seg = a.get("segmentation")
            iid = int(a["image_id"])
            if bbox is None and seg is not None:
                w, h = sizes[iid]
                try:
                    m = decode_segmentation(seg, h, w)
                except Exception:  # noqa: BLE001 - any decoding fault is a bad file
                    raise InputError(f"annotations[{i}] has a segmentation that cannot be decoded", path) from None
                rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
                bbox = [0, 0, 0, 0] if rows.size == 0 else [cols[0], rows[0], cols[-1] + 1 - cols[0], rows[-1] + 1 - rows[0]]
            try:
                x, y, bw, bh = (float(v) for v in bbox)
            except (TypeError, ValueError):
                raise InputError(f"annotations[{i}] needs a 'bbox' [x, y, w, h] or a 'segmentation'", path) from None
            if not np.all(np.isfinite([x, y, bw, bh])) or bw < 0 or bh < 0:
                raise InputError(f"annotations[{i}] has a bad bbox {bbox}", path)
            ann = CocoAnnotation(
                id=int(a.get("id", i + 1)),
                image_id=iid,
                category=category_names[cid],
                label=label,
                bbox_xyxy=np.array([x, y, x + bw, y + bh], np.float32),
                segmentation=seg,
                iscrowd=int(a.get("iscrowd", 0) or 0),
            )
            ds._by_image.setdefault(iid, []).append(ann)
        return ds

    # ------------------------------------------------------------------ access
    def annotations(self, image_id: int) -> list[CocoAnnotation]:
        """The mapped (non-null) annotations of one image."""
        return list(self._by_image.get(int(image_id), []))

    def all_annotations(self) -> list[CocoAnnotation]:
        return [a for img in self.images for a in self._by_image.get(img.id, [])]

    def image(self, image_id: int) -> CocoImage:
        for img in self.images:
            if img.id == int(image_id):
                return img
        raise KeyError(image_id)

    def mask(self, ann: CocoAnnotation) -> np.ndarray | None:
        """The annotation's mask as bool (H, W), or None when it has only a box."""
        if not ann.has_mask:
            return None
        img = self.image(ann.image_id)
        try:
            return decode_segmentation(ann.segmentation, img.height, img.width)
        except Exception:  # noqa: BLE001
            raise InputError(f"annotation {ann.id} has a segmentation that cannot be decoded", self.path) from None

    def image_path(self, image: CocoImage, image_dir: str | Path) -> Path:
        """Where the photo of ``image`` is: ``image_dir/file_name`` (or its base name)."""
        image_dir = Path(image_dir)
        p = image_dir / image.file_name
        if not p.is_file():
            alt = image_dir / Path(image.file_name).name
            if alt.is_file():
                return alt
        return p

    @property
    def licence(self) -> str | None:
        """The licence recorded in the file's ``info`` (if any)."""
        for key in ("license", "licence"):
            if isinstance(self.info.get(key), str):
                return self.info[key]
        return None

"""COCO reading and the dataset-class -> ripeness mapping (p2ag.io.coco)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from p2ag.errors import InputError
from p2ag.io.coco import CocoDataset, decode_segmentation, load_class_map, map_category

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def _coco(tmp_path: Path, categories: list[str], anns: list[dict], name: str = "a.json") -> Path:
    data = {
        "images": [{"id": 1, "file_name": "x.png", "width": 20, "height": 10}],
        "categories": [{"id": i + 1, "name": n} for i, n in enumerate(categories)],
        "annotations": [{"id": i + 1, "image_id": 1, **a} for i, a in enumerate(anns)],
    }
    p = tmp_path / name
    p.write_text(json.dumps(data))
    return p


@pytest.mark.parametrize(
    "name,label",
    [("b_fully_ripened", "ripe"), ("l_half_ripened", "half_ripe"), ("b_green", "unripe"), ("red", "ripe"),
     ("green", "unripe"), ("rotten", "rotten"), ("half_ripe", "half_ripe")],
)
def test_builtin_names(name: str, label: str) -> None:
    assert map_category(name) == label


def test_ok_ng_only_when_asked() -> None:
    with pytest.raises(KeyError):
        map_category("NG")
    assert map_category("NG", ok_ng=True) == "rotten"
    assert map_category("OK", ok_ng=True) == "ripe"


def test_class_map_overrides_and_null_skips(tmp_path: Path) -> None:
    cmap = tmp_path / "map.json"
    cmap.write_text(json.dumps({"leaf": None, "red": "half_ripe"}))
    p = _coco(tmp_path, ["red", "leaf"], [{"category_id": 1, "bbox": [1, 2, 3, 4]}, {"category_id": 2, "bbox": [0, 0, 1, 1]}])
    ds = CocoDataset.load(p, class_map=load_class_map(cmap))
    anns = ds.all_annotations()
    assert [a.label for a in anns] == ["half_ripe"]
    assert ds.skipped == 1 and ds.skipped_by_category == {"leaf": 1}
    np.testing.assert_allclose(anns[0].bbox_xyxy, [1, 2, 4, 6])


def test_unmapped_name_lists_names(tmp_path: Path) -> None:
    p = _coco(tmp_path, ["b_green", "weird"], [{"category_id": 1, "bbox": [0, 0, 1, 1]}, {"category_id": 2, "bbox": [0, 0, 1, 1]}])
    with pytest.raises(InputError) as exc:
        CocoDataset.load(p)
    msg = str(exc.value)
    assert "weird" in msg and "b_green" in msg and str(p) in msg and "\n" not in msg


@pytest.mark.parametrize("content", ["{not json", json.dumps({"images": []}), json.dumps([1, 2])])
def test_bad_files(tmp_path: Path, content: str) -> None:
    p = tmp_path / "bad.json"
    p.write_text(content)
    with pytest.raises(InputError, match="bad.json"):
        CocoDataset.load(p)


def test_bad_class_map_value(tmp_path: Path) -> None:
    cmap = tmp_path / "map.json"
    cmap.write_text(json.dumps({"x": "overripe"}))
    with pytest.raises(InputError, match="overripe"):
        load_class_map(cmap)


def test_polygon_and_rle_decode(tmp_path: Path) -> None:
    # a 4x3 rectangle: columns 2..5, rows 1..3 (polygon corners on pixel edges)
    poly = [[2, 1, 6, 1, 6, 4, 2, 4]]
    m = decode_segmentation(poly, 10, 20)
    assert m.shape == (10, 20) and m.dtype == bool
    assert m.sum() == 12 and m[1:4, 2:6].all()
    from pycocotools import mask as mu

    rle = mu.encode(np.asfortranarray(m.astype(np.uint8)))
    rle["counts"] = rle["counts"].decode("ascii")
    assert (decode_segmentation(rle, 10, 20) == m).all()
    # box derived from the mask when bbox is missing
    p = _coco(tmp_path, ["red"], [{"category_id": 1, "segmentation": poly}])
    ds = CocoDataset.load(p)
    (ann,) = ds.all_annotations()
    np.testing.assert_allclose(ann.bbox_xyxy, [2, 1, 6, 4])
    assert (ds.mask(ann) == m).all()


@pytest.mark.needs_data
def test_real_laboro_file() -> None:
    path = DATA / "laboro-tomato" / "train" / "annotations.json"
    if not path.is_file():
        pytest.skip(f"real data not found at {path}")
    ds = CocoDataset.load(path)
    labels = {a.label for a in ds.all_annotations()}
    assert labels == {"ripe", "half_ripe", "unripe"}
    assert "non-commercial" in (ds.licence or "")

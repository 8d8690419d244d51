"""Property tests (hypothesis, derandomised): the readers at the edge either return checked data
or raise one InputError, for any camera.json, COCO file or model file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from p2ag.errors import InputError

SETTINGS = settings(max_examples=120, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

# numbers a hostile file may hold; NaN/Infinity are written as the non-standard JSON literals
NUMBERS = st.one_of(
    st.integers(min_value=-(10**40), max_value=10**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 1e-300, 1e308, 5e-324, 640, 480, 320.0, 239.5]),
)
JUNK = st.one_of(NUMBERS, st.none(), st.booleans(), st.text(max_size=5), st.lists(NUMBERS, max_size=3))


def _write(tmp_path: Path, name: str, data) -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(data))  # allow_nan: NaN and Infinity literals on purpose
    return p


# ----------------------------------------------------------------------------- camera.json
@SETTINGS
@given(values=st.fixed_dictionaries({k: st.one_of(NUMBERS, JUNK) for k in ("fx", "fy", "cx", "cy", "width", "height")}),
       pose=st.one_of(st.none(), st.lists(st.lists(NUMBERS, min_size=4, max_size=4), min_size=4, max_size=4), JUNK))
def test_camera_json_is_checked_or_refused(tmp_path, values, pose):
    from p2ag.io.frames import MAX_PIXELS, read_camera_json

    data = dict(values, frames={"f0": {"T_base_cam": pose}})
    path = _write(tmp_path, "camera.json", data)
    try:
        camera, poses = read_camera_json(path)
    except InputError as exc:
        assert str(exc).startswith(str(path)) and "\n" not in str(exc)
        return
    w, h = camera.size
    assert 1 <= w * h <= MAX_PIXELS
    assert all(math.isfinite(v) for v in (camera.fx, camera.fy, camera.cx, camera.cy)) and camera.fx > 0 and camera.fy > 0
    for T in poses.values():
        assert np.all(np.isfinite(T)) and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-4)


# ----------------------------------------------------------------------------- COCO
COORD = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-50, 150), st.sampled_from([1e30, -1e30, 0.0]))
POLYGON = st.lists(COORD, min_size=0, max_size=12)
SEGMENTATION = st.one_of(
    st.none(), st.lists(POLYGON, max_size=3), JUNK,
    st.fixed_dictionaries({"size": st.one_of(st.just([40, 60]), st.lists(st.integers(-2, 100), max_size=3)),
                           "counts": st.one_of(st.lists(st.integers(-5, 3000), max_size=6), st.text(max_size=12), JUNK)}),
)
ID = st.one_of(st.integers(1, 3), st.just("x"), st.none(), st.floats(allow_nan=True), st.booleans())


@SETTINGS
@given(image_id=ID, category_id=ID, ann_id=st.one_of(st.integers(1, 5), ID), bbox=st.one_of(st.none(), st.lists(COORD, max_size=5), JUNK),
       segmentation=SEGMENTATION, width=st.one_of(st.just(60), JUNK), drop=st.sampled_from([None, "bbox", "height", "file_name", "id"]))
def test_coco_files_are_checked_or_refused(tmp_path, image_id, category_id, ann_id, bbox, segmentation, width, drop):
    from p2ag.io.coco import CocoDataset
    from p2ag.segmentation.yolact.data import read_coco

    image = {"id": 1, "file_name": "a.png", "width": width, "height": 40}
    ann = {"id": ann_id, "image_id": image_id, "category_id": category_id, "bbox": bbox, "segmentation": segmentation}
    for d in (image, ann):
        if drop in d:
            del d[drop]
    data = {"images": [image], "annotations": [ann], "categories": [{"id": 1, "name": "ripe"}]}
    path = _write(tmp_path, "coco.json", data)
    for reader in (read_coco, CocoDataset.load):
        try:
            result = reader(path)
        except InputError as exc:
            assert "\n" not in str(exc)
            continue
        if isinstance(result, CocoDataset):
            for a in result.all_annotations():
                assert np.all(np.isfinite(a.bbox_xyxy))
                m = result.mask(a)
                assert m is None or (m.shape == (40, 60) and m.dtype == bool)


# ----------------------------------------------------------------------------- model files
@SETTINGS
@given(coef=st.one_of(st.lists(NUMBERS, min_size=3, max_size=3), JUNK), intercept=st.one_of(NUMBERS, JUNK),
       scale=st.one_of(st.lists(NUMBERS, min_size=3, max_size=3), JUNK), threshold=st.one_of(NUMBERS, JUNK),
       drop=st.sampled_from([None, "coef", "intercept", "mean", "features"]))
def test_pick_model_files_are_checked_or_refused(tmp_path, coef, intercept, scale, threshold, drop):
    from p2ag.decision.pick import MODEL_FORMAT, PAPER_FEATURES, PickModel

    data = {"format": MODEL_FORMAT, "name": "fuzz", "features": list(PAPER_FEATURES), "coef": coef, "intercept": intercept,
            "mean": [0.4, 0.05, 3000.0], "scale": scale, "threshold": threshold}
    if drop:
        del data[drop]
    path = _write(tmp_path, "pick.json", data)
    try:
        model = PickModel.load(path)
    except InputError as exc:
        assert "pick.json" in str(exc) and "\n" not in str(exc)
        return
    p = model.predict_proba(np.array([[0.4, 0.05, 3000.0], [1e3, -1e3, 1e9]]))
    assert np.all(np.isfinite(p)) and np.all((0 <= p) & (p <= 1)) and 0 <= model.threshold <= 1


@pytest.fixture(scope="module")
def shipped_arrays():
    from p2ag.classification.model import DEFAULT_MODEL

    with np.load(DEFAULT_MODEL, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


@SETTINGS
@given(key=st.sampled_from(["scaler_mean", "scaler_scale", "coef", "intercept", "classes"]),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-3, 10)),
       reshape=st.sampled_from([None, "flat", "short", "empty"]), extra=st.sampled_from([None, "gate__kind", "junk"]))
def test_ripeness_model_files_are_checked_or_refused(tmp_path, shipped_arrays, key, value, reshape, extra):
    from p2ag.classification.model import RipenessClassifier

    arrays = {k: v.copy() for k, v in shipped_arrays.items()}
    a = arrays[key].astype(np.float64) if key != "classes" else arrays[key]
    a.reshape(-1)[0] = value
    if reshape == "flat":
        a = a.reshape(-1)
    elif reshape == "short":
        a = a.reshape(-1)[:-1]
    elif reshape == "empty":
        a = a.reshape(-1)[:0]
    arrays[key] = a.astype(shipped_arrays[key].dtype)
    if extra:
        arrays[extra] = np.array("lr") if extra == "gate__kind" else np.zeros(3)
    path = tmp_path / "m.npz"
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    try:
        model = RipenessClassifier.load(path)
    except InputError as exc:
        assert "m.npz" in str(exc) and "\n" not in str(exc)
        return
    X = np.random.default_rng(0).normal(0, 3, (5, model.scaler_mean.size)).astype(np.float32)
    p = model.predict_proba_features(X)
    assert p.shape == (5, 4) and np.all(np.isfinite(p)) and np.allclose(p.sum(1), 1, atol=1e-4)

"""The hardened edge of p2ag.io: strict JSON, image headers, codec messages, atomic writes, the run folder."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import cv2
import numpy as np
import pytest

from p2ag.errors import InputError


# ----------------------------------------------------------------------------- jsonfile
@pytest.mark.parametrize("text, fault", [
    ("[" * 65 + "]" * 65, "nested deeper than 64"),
    ('{"a": ' + "1" * 31 + "}", "integer with 31 digits"),
    ('{"a": NaN}', "NaN is not a number"),
    ('{"a": -Infinity}', "-Infinity is not a number"),
    ('{"a": 1e999}', "out of range"),
    ('{"a": [1, 2', "JSONDecodeError"),
])
def test_read_json_refuses_what_a_strict_reader_would(tmp_path, text, fault):
    from p2ag.io.jsonfile import read_json

    p = tmp_path / "x.json"
    p.write_text(text)
    with pytest.raises(InputError, match=fault) as info:
        read_json(p)
    assert str(info.value).startswith(str(p))


def test_read_json_keeps_good_files_and_brackets_inside_strings(tmp_path):
    from p2ag.io.jsonfile import nesting_depth, read_json

    p = tmp_path / "x.json"
    p.write_text(json.dumps({"s": "[" * 200 + '\\"{', "n": [[1.5, -2, 1e300]], "big": 10**29}))
    assert read_json(p)["n"] == [[1.5, -2, 1e300]]
    assert nesting_depth(p.read_text()) == 3


def test_read_json_reports_files_that_are_not_files(tmp_path):
    from p2ag.io.jsonfile import read_json

    os.mkfifo(tmp_path / "fifo.json")
    (tmp_path / "dangling.json").symlink_to(tmp_path / "nowhere.json")
    with pytest.raises(InputError, match="FIFO"):
        read_json(tmp_path / "fifo.json")
    with pytest.raises(InputError, match="dangling symbolic link"):
        read_json(tmp_path / "dangling.json")
    with pytest.raises(InputError, match="folder"):
        read_json(tmp_path)


# ----------------------------------------------------------------------------- images
def _jpeg(h=72, w=96):
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), (5, 5), 0)
    return cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()


def test_image_header_is_read_without_decoding_and_capped(tmp_path):
    from p2ag.io.frames import image_header

    from ..fuzz.mutations import png_bomb

    p = tmp_path / "bomb.png"
    p.write_bytes(png_bomb(20000, 20000))
    with pytest.raises(InputError, match="declares 20000x20000"):
        image_header(p)
    assert image_header(p, max_pixels=10**9) == ("PNG", 20000, 20000)


def test_a_corrupt_jpeg_is_an_error_unless_allowed_and_libjpeg_stays_quiet(tmp_path, capfd):
    from p2ag.io.frames import read_rgb

    from ..fuzz.mutations import flip_bits

    data, p = _jpeg(), tmp_path / "x.jpg"
    for seed in range(300):  # find a flip that libjpeg reports as corrupt data but still decodes
        p.write_bytes(data[:700] + flip_bits(data[700:-2], np.random.default_rng(seed), 2) + data[-2:])
        try:
            read_rgb(p)
        except InputError as exc:
            if "corrupt JPEG data" in str(exc):
                break
    else:
        pytest.fail("no flip gave a corrupt-data warning")
    capfd.readouterr()
    with pytest.raises(InputError, match="pass `allow_corrupt_jpeg` to accept it"):
        read_rgb(p)
    assert read_rgb(p, allow_corrupt_jpeg=True).shape == (72, 96, 3)
    assert capfd.readouterr().err == ""  # libjpeg's own lines were captured, not printed


def test_expected_size_is_checked_before_decoding(tmp_path):
    from p2ag.io.frames import read_rgb

    p = tmp_path / "x.jpg"
    p.write_bytes(_jpeg())
    with pytest.raises(InputError, match="image is 96x72 but camera.json says 640x480"):
        read_rgb(p, expect_size=(640, 480))


# ----------------------------------------------------------------------------- atomic writes
def test_atomic_writes_are_0644_short_named_and_strict(tmp_path):
    from p2ag.io.atomic import write_json

    long = tmp_path / ("n" * 250 + ".json")
    write_json(long, {"a": 1})
    assert stat.S_IMODE(long.stat().st_mode) == 0o644
    with pytest.raises(ValueError, match="non-finite"):
        write_json(tmp_path / "nan.json", {"a": float("nan")})
    assert sorted(p.name for p in tmp_path.iterdir()) == [long.name]  # no temporary file, no nan.json


def test_a_failed_write_names_the_target_and_leaves_nothing(tmp_path):
    from p2ag.io.atomic import write_json

    (tmp_path / "taken.json").mkdir()
    with pytest.raises(OSError) as info:
        write_json(tmp_path / "taken.json", {"a": 1})
    assert info.value.filename == str(tmp_path / "taken.json")
    assert [p.name for p in tmp_path.iterdir()] == ["taken.json"]


# ----------------------------------------------------------------------------- the run folder
def test_run_output_locks_rolls_back_and_marks_complete(tmp_path):
    from p2ag.io.run_output import RunOutput

    out = tmp_path / "out"
    with pytest.raises(RuntimeError):
        with RunOutput(out, tmp_path / "in", ["a", "b"], (".json",)) as o:
            o.write_json("a.json", {"frame": "a"})
            with pytest.raises(InputError, match="another p2ag run"):  # a second run into the same folder
                with RunOutput(out, tmp_path / "in", ["a"], (".json",)):
                    pass
            raise RuntimeError("disk on fire")
    assert not out.exists()  # created by the run: removed whole

    out.mkdir()
    with pytest.raises(RuntimeError):
        with RunOutput(out, None, ["a"], (".json",)) as o:
            o.write_json("a.json", {"frame": "a"})
            raise RuntimeError("disk on fire")
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["status"] == "failed" and "disk on fire" in manifest["error"]
    assert sorted(p.name for p in out.iterdir()) == ["run.json"]

    with RunOutput(out, None, ["a"], (".json",)) as o:
        o.write_json("a.json", {"frame": "a"})
        assert json.loads((out / "run.json").read_text())["status"] == "incomplete"
        o.finish(fruit=0)
    assert json.loads((out / "run.json").read_text())["status"] == "complete"
    assert sorted(p.name for p in out.iterdir()) == ["a.json", "run.json"]  # the lock is gone


@pytest.mark.parametrize("where", ["after_rename", "before_rename"])
def test_an_interrupt_inside_a_write_still_rolls_back_whole(tmp_path, monkeypatch, where):
    """SIGTERM lands anywhere: right after a file is renamed into place (before any bookkeeping
    after the call), or while its temporary file exists. Both leave nothing (CI saw the first)."""
    from p2ag.io import atomic, run_output

    def interrupted_write(path, data, indent=2):
        if where == "after_rename":
            atomic.write_json(path, data)
        else:
            (Path(path).parent / f"{atomic.TMP_PREFIX}abcd{atomic.TMP_SUFFIX}.json").write_text("{")
        raise KeyboardInterrupt

    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        with run_output.RunOutput(out, None, ["a", "b"], (".json",)) as o:
            o.write_json("a.json", {"frame": "a"})
            monkeypatch.setattr(run_output, "write_json", interrupted_write)
            o.write_json("b.json", {"frame": "b"})
    assert not out.exists()


def test_run_output_refuses_a_folder_inside_the_input_and_names_that_do_not_fit(tmp_path):
    from p2ag.io.run_output import RunOutput

    with pytest.raises(InputError, match="inside the input folder"):
        RunOutput(tmp_path / "in" / "rgb", tmp_path / "in", ["a"], (".json",))
    with pytest.raises(InputError, match="too long"):
        RunOutput(tmp_path / "out", tmp_path / "in", ["x" * 252], (".json",))
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- COCO RLE strings
def test_rle_strings_decode_as_pycocotools_encodes_them():
    from pycocotools import mask as mask_utils

    from p2ag.io.coco import check_segmentation, rle_string_counts

    rng = np.random.default_rng(4)
    for _ in range(20):
        m = cv2.dilate((rng.random((37, 53)) > 0.97).astype(np.uint8), np.ones((5, 5), np.uint8))
        rle = mask_utils.encode(np.asfortranarray(m))
        counts = rle_string_counts(rle["counts"].decode())
        assert sum(counts) == m.size
        flat = np.repeat(np.arange(len(counts)) % 2, counts).astype(np.uint8)
        np.testing.assert_array_equal(flat.reshape(53, 37).T, m)  # column-major runs
        assert check_segmentation({"size": [37, 53], "counts": rle["counts"].decode()}, 37, 53) is None
    assert "do not add up" in check_segmentation({"size": [37, 53], "counts": [5, 7]}, 37, 53)

"""The fuzz cases: every fault class of issue 15, generated with a fixed seed.

A case is ``Case(id, fault_class, mutate, expect)``: ``mutate(root, out)`` damages a copy of the
small frame folder ``root`` (see conftest.make_folder) and returns the ``p2ag`` arguments to run
(``None``: the default ``run --frames root --out out --segmenter classical``); ``expect`` is
``"reject"`` (exit 2, one line, nothing new in OUT), ``"fine"`` (exit 0, strict JSON outputs) or
``"either"`` (a damaged file that may still decode cleanly: whichever happens must be one of the two).
"""

from __future__ import annotations

import json
import os
import socket
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

SEED = 15
RUN = ("--segmenter", "classical", "--no-overlays")
SIZE = (96, 72)
FRAME_NAMES = ("f0", "f1", "f2")


def make_folder(root: Path, names=FRAME_NAMES, jpeg: str | None = "f2", size=SIZE) -> Path:
    """A frame folder of ``names`` (synthetic RGB-D with camera poses, two fruit); ``jpeg``: the
    frame stored as .jpg instead of .png."""
    import cv2

    from p2ag.io.frames import FrameFolderWriter
    from p2ag.synthetic import Sphere, render_spheres
    from p2ag.types import CameraIntrinsics

    cam = CameraIntrinsics.from_fov(size[0], size[1], np.deg2rad(58))
    spheres = [Sphere((-0.06, -0.02, 0.45), 0.035, "ripe"), Sphere((0.07, 0.04, 0.55), 0.03, "half_ripe")]
    writer = FrameFolderWriter(root, cam)
    for i, name in enumerate(names):
        frame, _ = render_spheres(spheres, cam, seed=i, name=name)
        writer.add(name, frame.rgb, frame.depth_m, frame.T_base_cam)
    writer.close()
    if jpeg is not None and jpeg in names:
        png = root / "rgb" / f"{jpeg}.png"
        cv2.imwrite(str(root / "rgb" / f"{jpeg}.jpg"), cv2.imread(str(png)), [cv2.IMWRITE_JPEG_QUALITY, 90])
        png.unlink()
    return root


@dataclass(frozen=True)
class Case:
    id: str
    fault_class: str
    mutate: Callable[[Path, Path], list | None]
    expect: str


def default_args(root: Path, out: Path, *extra) -> list:
    return ["run", "--frames", root, "--out", out, *RUN, *extra]


# ----------------------------------------------------------------------------- file helpers
def png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_bomb(width: int, height: int, bit_depth: int = 8, colour_type: int = 2) -> bytes:
    """A small PNG whose header declares ``width`` x ``height`` (its data: a short run of zeros)."""
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0)
    idat = zlib.compress(b"\0" * (1 << 20), 9)
    return b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", idat) + png_chunk(b"IEND", b"")


def jpeg_with_size(data: bytes, width: int, height: int) -> bytes:
    """The JPEG ``data`` with its SOF marker patched to declare ``width`` x ``height``."""
    b = bytearray(data)
    i = 2
    while i < len(b) - 9:
        if b[i] == 0xFF and b[i + 1] in (0xC0, 0xC1, 0xC2):
            b[i + 5:i + 7] = struct.pack(">H", height)
            b[i + 7:i + 9] = struct.pack(">H", width)
            return bytes(b)
        seg = struct.unpack(">H", b[i + 2:i + 4])[0]
        i += 2 + seg
    raise AssertionError("no SOF marker")


def flip_bits(data: bytes, rng: np.random.Generator, n: int, start: int = 0) -> bytes:
    b = bytearray(data)
    for _ in range(n):
        pos = int(rng.integers(start, len(b)))
        b[pos] ^= 1 << int(rng.integers(0, 8))
    return bytes(b)


def set_camera(root: Path, key: str, raw: str) -> None:
    """Replace camera.json's ``key`` by the raw JSON text ``raw`` (which may be invalid JSON on purpose)."""
    cam = json.loads((root / "camera.json").read_text())
    cam[key] = "__RAW__"
    (root / "camera.json").write_text(json.dumps(cam).replace('"__RAW__"', raw))


def set_pose(root: Path, frame: str, raw: str) -> None:
    cam = json.loads((root / "camera.json").read_text())
    cam["frames"][frame]["T_base_cam"] = "__RAW__"
    (root / "camera.json").write_text(json.dumps(cam).replace('"__RAW__"', raw))


def replace_with(path: Path, kind: str) -> None:
    """Put something that is not a regular file at ``path``."""
    if path.exists() or path.is_symlink():
        if path.is_dir() and not path.is_symlink():
            import shutil

            shutil.rmtree(path)
        else:
            path.unlink()
    if kind == "dangling_symlink":
        path.symlink_to(path.parent / "no-such-file.png")
    elif kind == "looping_symlink":
        other = path.parent / f"{path.name}.loop"
        path.symlink_to(other)
        other.symlink_to(path)
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "directory":
        path.mkdir()
    elif kind == "dev_zero":
        path.symlink_to("/dev/zero")
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        try:
            s.bind(str(path))
        finally:
            s.close()
    else:
        raise AssertionError(kind)


def write_npz_member(path: Path, name: str, header_shape: tuple, dtype: str = "<f8", payload: bytes = b"") -> None:
    """Add an .npy member whose header declares ``header_shape`` (with little real data) to an .npz."""
    import zipfile

    header = {"descr": dtype, "fortran_order": False, "shape": header_shape}
    text = repr(header).encode("latin1")
    pad = 64 - (10 + len(text) + 1) % 64
    blob = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text) + pad + 1) + text + b" " * pad + b"\n" + payload
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr(f"{name}.npy", blob)


# ----------------------------------------------------------------------------- the cases
def _cases() -> list[Case]:
    rng = np.random.default_rng(SEED)
    cases: list[Case] = []

    def add(cid, cls, fn, expect):
        cases.append(Case(f"{cls}-{cid}", cls, fn, expect))

    # --- truncated images (PNG frame f0, JPEG frame f2)
    for rel in ("rgb/f0.png", "rgb/f2.jpg", "depth/f1.png"):
        for frac in (0.0, 0.02, 0.1, 0.3, 0.5, 0.7, 0.9, 0.97):
            def fn(root, out, rel=rel, frac=frac):
                p = root / rel
                data = p.read_bytes()
                p.write_bytes(data[: max(0, int(len(data) * frac))] if frac else b"")
            add(f"{rel.replace('/', '_')}-{frac}", "image_truncated", fn, "reject" if frac <= 0.7 else "either")
    # --- bit flips (PNG, JPEG, depth); JPEG also with --allow-corrupt-jpeg
    for rel, n_cases in (("rgb/f0.png", 20), ("rgb/f2.jpg", 30), ("depth/f1.png", 10)):
        for k in range(n_cases):
            n = int(rng.choice([1, 2, 8, 32]))
            seed = int(rng.integers(1 << 31))

            def fn(root, out, rel=rel, n=n, seed=seed):
                p = root / rel
                p.write_bytes(flip_bits(p.read_bytes(), np.random.default_rng(seed), n, start=8 if rel.endswith(".png") else 2))
            add(f"{rel.replace('/', '_')}-{k}-{n}bits", "image_bitflip", fn, "either")
    for k in range(10):
        n, seed = int(rng.choice([4, 16, 64])), int(rng.integers(1 << 31))

        def fn(root, out, n=n, seed=seed):
            p = root / "rgb" / "f2.jpg"
            data = p.read_bytes()
            p.write_bytes(data[:600] + flip_bits(data[600:-2], np.random.default_rng(seed), n) + data[-2:])
            return default_args(root, out, "--allow-corrupt-jpeg")
        add(f"allow-{k}-{n}bits", "image_bitflip_allowed", fn, "either")

    # --- files that are no (usable) images
    def not_image(content):
        def fn(root, out):
            (root / "rgb" / "f0.png").write_bytes(content() if callable(content) else content)
        return fn

    def gif_bytes():
        from PIL import Image
        import io

        buf = io.BytesIO()
        Image.new("RGB", (96, 72), (200, 30, 30)).save(buf, format="GIF")
        return buf.getvalue()

    def bmp_bytes():
        import cv2

        return cv2.imencode(".bmp", np.zeros((72, 96, 3), np.uint8))[1].tobytes()

    def png_of(shape, dtype):
        import cv2

        return cv2.imencode(".png", np.full(shape, 100, dtype))[1].tobytes()

    for cid, content, expect in (
        ("empty", b"", "reject"), ("text", b"hello, I am not a PNG\n", "reject"),
        ("random", bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8)), "reject"),
        ("gif", gif_bytes, "reject"), ("bmp", bmp_bytes, "reject"), ("png_signature_only", b"\x89PNG\r\n\x1a\n", "reject"),
        ("wrong_size", lambda: png_of((50, 60, 3), np.uint8), "reject"),
        ("rgba", lambda: png_of((72, 96, 4), np.uint8), "fine"), ("grey", lambda: png_of((72, 96), np.uint8), "fine"),
        ("rgb16", lambda: png_of((72, 96, 3), np.uint16), "fine"),
    ):
        add(cid, "not_an_image", not_image(content), expect)

    # --- decompression bombs (small files that declare huge images)
    for cid, data in (("png_20000", lambda: png_bomb(20000, 20000)), ("png16_20000", lambda: png_bomb(20000, 20000, 16)),
                      ("png_65535", lambda: png_bomb(65535, 65535, 16, 6)), ("png_1x2e9", lambda: png_bomb(1, 2_000_000_000, 8, 0)),
                      ("png_2e9x1", lambda: png_bomb(2_000_000_000, 1, 8, 0))):
        add(cid, "decompression_bomb", not_image(data), "reject")

    def jpeg_bomb(root, out):
        p = root / "rgb" / "f2.jpg"
        p.write_bytes(jpeg_with_size(p.read_bytes(), 60000, 60000))
    add("jpeg_60000", "decompression_bomb", jpeg_bomb, "reject")

    def camera_bomb(root, out):
        cam = json.loads((root / "camera.json").read_text())
        cam.update(width=20000, height=20000, fx=20000.0, fy=20000.0, cx=10000.0, cy=10000.0)
        (root / "camera.json").write_text(json.dumps(cam))
        (root / "rgb" / "f0.png").write_bytes(png_bomb(20000, 20000))
    add("camera_and_png_20000", "decompression_bomb", camera_bomb, "reject")

    def depth_bomb(root, out):
        (root / "depth" / "f1.png").write_bytes(png_bomb(20000, 20000, 16, 0))
    add("depth_png_20000", "decompression_bomb", depth_bomb, "reject")

    # --- depth images
    def depth_of(content):
        def fn(root, out):
            (root / "depth" / "f1.png").write_bytes(content())
        return fn

    for cid, content in (("8bit", lambda: png_of((72, 96), np.uint8)), ("wrong_size", lambda: png_of((36, 48), np.uint16)),
                         ("rgb16", lambda: png_of((72, 96, 3), np.uint16)), ("empty", lambda: b""),
                         ("jpeg", _jpeg_grey)):
        add(cid, "depth", depth_of(content), "reject")

    def depth_missing(root, out):
        (root / "depth" / "f1.png").unlink()
    add("missing", "depth", depth_missing, "reject")

    def depth_full_range(root, out):
        import cv2

        cv2.imwrite(str(root / "depth" / "f1.png"), np.full((72, 96), 65535, np.uint16))
    add("all_65535mm", "depth", depth_full_range, "fine")

    def depth_zero(root, out):
        import cv2

        cv2.imwrite(str(root / "depth" / "f1.png"), np.zeros((72, 96), np.uint16))
    add("all_zero", "depth", depth_zero, "fine")

    # --- absurd numbers in camera.json
    absurd = [("1" + "0" * 400, "reject"), ("-" + "1" * 40, "reject"), ("1e-300", "reject"), ("1e308", "reject"),
              ("1e400", "reject"), ("NaN", "reject"), ("Infinity", "reject"), ("-Infinity", "reject"), ('"abc"', "reject"),
              ("null", "reject"), ("true", "reject"), ("[]", "reject"), ("{}", "reject"), ("-1", None), ("0", None),
              ("1e5", "reject"), ("5e-324", "reject")]
    for key in ("fx", "fy", "cx", "cy", "width", "height"):
        for raw, expect in absurd:
            if key in ("cx", "cy") and raw in ("-1", "0", "1e-300", "5e-324"):
                expect = "fine"  # a principal point at (or just off) the image's corner is plausible
            elif expect is None:
                expect = "reject"

            def fn(root, out, key=key, raw=raw):
                set_camera(root, key, raw)
            add(f"{key}={raw[:12]}", "camera_numbers", fn, expect)
    for key, raw in (("width", "96.5"), ("width", "96.0"), ("height", "72"), ("fx", "3000"), ("fx", "90"), ("cx", "-50")):
        expect = {"96.5": "reject", "96.0": "fine", "72": "fine", "3000": "fine", "90": "fine", "-50": "fine"}[raw]

        def fn(root, out, key=key, raw=raw):
            set_camera(root, key, raw)
        add(f"{key}={raw}", "camera_numbers", fn, expect)

    # --- poses
    good = np.eye(4)
    good[:3, :3] = [[0, 0, 1], [-1, 0, 0], [0, -1, 0]]
    good[:3, 3] = [0.1, 0.0, 0.8]

    def pose_text(T):
        return json.dumps(np.asarray(T).tolist())

    bad_poses = {
        "huge_int": pose_text(good).replace("0.8", "1" + "0" * 400, 1),
        "nan": pose_text(good).replace("0.8", "NaN", 1),
        "inf": pose_text(good).replace("0.8", "Infinity", 1),
        "1e300": pose_text(good).replace("0.8", "1e300", 1),
        "scaled": pose_text(np.diag([2.0, 2.0, 2.0, 1.0])),
        "reflection": pose_text(np.diag([-1.0, 1.0, 1.0, 1.0])),
        "3x4": pose_text(good[:3]),
        "5x5": pose_text(np.eye(5)),
        "ragged": "[[1, 0, 0, 0], [0, 1, 0], [0, 0, 1, 0], [0, 0, 0, 1]]",
        "strings": json.dumps([["a"] * 4] * 4),
        "bottom_row": pose_text(np.vstack([good[:3], [0, 0, 1, 1]])),
        "number": "7",
    }
    for cid, raw in bad_poses.items():
        add(cid, "pose", lambda root, out, raw=raw: set_pose(root, "f0", raw), "reject")
    nudged = good.copy()
    nudged[:3, :3] += 1e-7
    add("nudged_1e-7", "pose", lambda root, out: set_pose(root, "f0", pose_text(nudged)), "fine")
    add("null", "pose", lambda root, out: set_pose(root, "f0", "null"), "fine")

    # --- JSON structure of camera.json
    def camera_text(text):
        def fn(root, out):
            p = root / "camera.json"
            p.write_bytes(text(p.read_bytes()) if callable(text) else text)
        return fn

    for cid, text in (
        ("deep_array_100000", b"[" * 100000 + b"]" * 100000), ("deep_object", b'{"a":' * 5000 + b"1" + b"}" * 5000),
        ("deep_in_frames", lambda b: b[:-1] + b', "x": ' + b"[" * 3000 + b"]" * 3000 + b"}"),
        ("not_json", b"{not json"), ("empty", b""), ("list", b"[1, 2, 3]"), ("string", b'"camera"'),
        ("invalid_utf8", b'{"fx": "\xff\xfe"}'), ("bom", lambda b: b"\xef\xbb\xbf" + b), ("truncated", lambda b: b[: len(b) // 2]),
        ("frames_list", lambda b: b.replace(b'"frames": {', b'"frames": [{', 1).replace(b"}}}", b"}}]}", 1)),
        ("nul_bytes", b"\0" * 1000),
    ):
        add(cid, "json_structure", camera_text(text), "reject")

    # --- things that are not regular files
    for rel in ("rgb/f0.png", "depth/f1.png", "camera.json"):
        for kind in ("dangling_symlink", "looping_symlink", "fifo", "directory", "dev_zero", "socket"):
            if rel == "camera.json" and kind == "socket":
                continue
            add(f"{rel.replace('/', '_')}-{kind}", "not_a_file", lambda root, out, rel=rel, kind=kind: replace_with(root / rel, kind),
                "reject")
    def dir_is_file(sub):
        def fn(root, out):
            _rmtree(root / sub)
            (root / sub).write_text("x")
        return fn
    add("rgb_dir_is_file", "not_a_file", dir_is_file("rgb"), "reject")
    add("depth_dir_is_file", "not_a_file", dir_is_file("depth"), "reject")

    # --- tiny frames (fine, and never NaN in the output)
    for w, h in ((1, 1), (2, 1), (1, 2), (3, 3), (1, 40), (40, 1), (7, 5)):
        def fn(root, out, w=w, h=h):
            _rmtree(root)
            make_folder(root, names=("t0", "t1"), jpeg="t1", size=(w, h))
        add(f"{w}x{h}", "tiny_frame", fn, "fine")

    # --- the output folder
    def out_args(make_out):
        def fn(root, out):
            return default_args(root, make_out(root, out))
        return fn

    add("empty_string", "output_folder", lambda root, out: ["run", "--frames", root, "--out", "", *RUN], "reject")
    add("blank", "output_folder", lambda root, out: ["run", "--frames", root, "--out", "  ", *RUN], "reject")
    add("inside_rgb", "output_folder", out_args(lambda root, out: root / "rgb" / "out"), "reject")
    add("is_input", "output_folder", out_args(lambda root, out: root), "reject")
    add("inside_input", "output_folder", out_args(lambda root, out: root / "results"), "reject")

    def is_file(root, out):
        out.write_text("I am a file")
        return default_args(root, out)
    add("is_a_file", "output_folder", is_file, "reject")

    def json_is_folder(root, out):
        (out / "f1.json").mkdir(parents=True)
        return default_args(root, out)
    add("frame_json_is_folder", "output_folder", json_is_folder, "reject")

    def manifest_is_folder(root, out):
        (out / "run.json").mkdir(parents=True)
        return default_args(root, out)
    add("manifest_is_folder", "output_folder", manifest_is_folder, "reject")

    def long_name(root, out):
        for sub, ext in (("rgb", ".png"), ("depth", ".png")):
            (root / sub / "f0.png").rename(root / sub / (("n" * 245) + ext))
        return ["run", "--frames", root, "--out", out, "--segmenter", "classical"]  # overlays: NAME_overlay.png > 255
    add("frame_name_245", "output_folder", long_name, "reject")

    def markup_names(root, out):
        for sub in ("rgb", "depth"):
            (root / sub / "f0.png").rename(root / sub / "[bold]x[red].png")
        new_root = root.parent / "in[" / "x]put"  # the path holds "[/x]", a closing tag for rich
        new_root.parent.mkdir()
        root.rename(new_root)
        return ["run", "--frames", new_root, "--out", out.parent / "out[" / "bold]", "--segmenter", "classical"]
    add("markup_in_paths", "output_folder", markup_names, "fine")

    def rename_f0(new_name):
        def fn(root, out):
            for sub in ("rgb", "depth"):
                os.rename(os.path.join(os.fsencode(root / sub), b"f0.png"), os.path.join(os.fsencode(root / sub), new_name))
        return fn
    add("frame_name_newline", "output_folder", rename_f0(b"a\nb.png"), "fine")
    add("frame_name_not_utf8", "output_folder", rename_f0(b"caf\xe9.png"), "reject")
    add("frame_name_unicode", "output_folder", rename_f0("tomate_rouge_\u756a\u8304.png".encode()), "fine")

    def existing_results(root, out):
        out.mkdir()
        (out / "old_result.json").write_text('{"frame": "old"}\n')
        return default_args(root, out)
    add("out_has_earlier_results", "output_folder", existing_results, "fine")

    def locked(root, out):
        import fcntl

        out.mkdir()
        fd = os.open(out / ".p2ag-run.lock", os.O_RDWR | os.O_CREAT, 0o644)
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.write(fd, b"12345\n")
        _HELD.append(fd)
        return default_args(root, out)
    add("locked_by_another_run", "output_folder", locked, "reject")

    # --- options
    for cid, args in (
        ("threads_0", ["--threads", "0"]), ("threads_-1", ["--threads", "-1"]), ("threads_100000", ["--threads", "100000"]),
        ("threads_abc", ["--threads", "abc"]), ("segmenter_foo", ["--segmenter", "foo"]), ("unknown_option", ["--frobnicate"]),
        ("model_missing", ["--model", "/no/such/model.onnx", "--segmenter", "yolact"]),
        ("classifier_missing", ["--classifier", "/no/such/clf.npz"]),
    ):
        add(cid, "options", lambda root, out, args=args: ["run", "--frames", root, "--out", out, "--segmenter", "classical", *args], "reject")
    add("frames_missing", "options", lambda root, out: ["run", "--out", out], "reject")
    add("frames_nonexistent", "options", lambda root, out: ["run", "--frames", root / "nope", "--out", out, *RUN], "reject")
    for cid, args in (
        ("demo_seed_-1", ["demo", "--seed", "-1", "--out"]), ("simulate_plants_0", ["simulate", "--plants", "0", "--out"]),
        ("simulate_width_8", ["simulate", "--plants", "1", "--width", "8", "--out"]),
        ("simulate_fov_nan", ["simulate", "--plants", "1", "--fov", "nan", "--out"]),
        ("simulate_seed_-1", ["simulate", "--plants", "1", "--seed", "-1", "--out"]),
        ("train_segmenter_batch_0", ["train", "segmenter", "--train", "a.json:imgs", "--batch", "0", "--out"]),
        ("train_segmenter_iters_0", ["train", "segmenter", "--train", "a.json:imgs", "--iters", "0", "--out"]),
        ("train_segmenter_lr_nan", ["train", "segmenter", "--train", "a.json:imgs", "--lr", "nan", "--out"]),
        ("train_classifier_C_0", ["train", "classifier", "--data", "a.json:imgs", "--C", "0", "--out"]),
        ("train_classifier_C_-1", ["train", "classifier", "--data", "a.json:imgs", "--C", "-1", "--out"]),
        ("train_classifier_C_nan", ["train", "classifier", "--data", "a.json:imgs", "--C", "nan", "--out"]),
        ("train_classifier_C_inf", ["train", "classifier", "--data", "a.json:imgs", "--C", "inf", "--out"]),
        ("train_classifier_k_0", ["train", "classifier", "--data", "a.json:imgs", "--model", "knn", "--k", "0", "--out"]),
        ("eval_harvest_plants_0", ["eval", "harvest", "--plants", "0", "--out"]),
        ("bench_repeats_0", ["bench", "--repeats", "0", "--out"]),
        ("bench_threads_100000", ["bench", "--threads", "100000", "--out"]),
    ):
        add(cid, "options", lambda root, out, args=args: [*args, out / "result"], "reject")

    # --- model files given to p2ag run
    def classifier_case(damage):
        def fn(root, out):
            import shutil

            from p2ag.classification.model import DEFAULT_MODEL

            p = root.parent / "clf.npz"
            shutil.copy(DEFAULT_MODEL, p)
            damage(p)
            return ["run", "--frames", root, "--out", out, "--segmenter", "classical", "--classifier", p]
        return fn

    def rewrite_npz(change):
        def damage(p):
            with np.load(p, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            change(arrays)
            with open(p, "wb") as f:
                np.savez(f, **arrays)
        return damage

    for cid, damage in (
        ("extra_400MB_array", lambda p: write_npz_member(p, "payload", (50_000_000,))),
        ("extra_small_array", lambda p: write_npz_member(p, "extra", (3,), payload=b"\0" * 24)),
        ("object_array", lambda p: write_npz_member(p, "coef2", (1,), dtype="|O", payload=b"\0" * 8)),
        ("coef_declares_huge", lambda p: _replace_member(p, "coef", (100_000, 100_000))),
        ("scaler_nan", rewrite_npz(lambda a: a["scaler_mean"].__setitem__(0, np.nan))),
        ("scaler_inf", rewrite_npz(lambda a: a["scaler_scale"].__setitem__(1, np.inf))),
        ("scale_zero", rewrite_npz(lambda a: a["scaler_scale"].__setitem__(2, 0.0))),
        ("coef_nan", rewrite_npz(lambda a: a["coef"].__setitem__((0, 0), np.nan))),
        ("coef_shape", rewrite_npz(lambda a: a.__setitem__("coef", a["coef"][:, :10]))),
        ("no_coef", rewrite_npz(lambda a: a.pop("coef"))),
        ("format", rewrite_npz(lambda a: a.__setitem__("p2ag_format", np.array("other-v9")))),
        ("kind", rewrite_npz(lambda a: a.__setitem__("kind", np.array("forest")))),
        ("classes_out_of_range", rewrite_npz(lambda a: a.__setitem__("classes", np.array([0, 1, 2, 99])))),
        ("meta_not_json", rewrite_npz(lambda a: a.__setitem__("meta", np.array("{oops")))),
        ("not_a_zip", lambda p: p.write_bytes(b"PK\x03\x04 not really")),
        ("truncated", lambda p: p.write_bytes(p.read_bytes()[:1000])),
        ("empty", lambda p: p.write_bytes(b"")),
    ):
        add(cid, "model_file", classifier_case(damage), "reject")
    add("classifier_is_fifo", "model_file", classifier_case(lambda p: replace_with(p, "fifo")), "reject")

    # --- pick model files (eval harvest refuses them before simulating anything)
    def pick_case(change):
        def fn(root, out):
            from p2ag.models import MODELS_DIR

            data = json.loads((MODELS_DIR / "pick_paper.json").read_text())
            text = change(data)
            p = root.parent / "pick.json"
            p.write_text(text if isinstance(text, str) else json.dumps(data))
            return ["eval", "harvest", "--plants", "1", "--no-baseline", "--pick-model", p, "--out", out / "report.json"]
        return fn

    for cid, change in (
        ("intercept_nan", lambda d: json.dumps(d).replace(f'"intercept": {json.dumps(d["intercept"])}', '"intercept": NaN')),
        ("intercept_huge_int", lambda d: json.dumps(d).replace(f'"intercept": {json.dumps(d["intercept"])}', '"intercept": 1' + "0" * 400)),
        ("intercept_string", lambda d: d.__setitem__("intercept", "abc")),
        ("threshold_nan", lambda d: json.dumps(d).replace('"threshold": ', '"threshold": NaN, "x": ', 1)),
        ("threshold_2", lambda d: d.__setitem__("threshold", 2)),
        ("scale_zero", lambda d: d["scale"].__setitem__(0, 0)),
        ("coef_short", lambda d: d["coef"].pop()),
        ("coef_null", lambda d: d["coef"].__setitem__(0, None)),
        ("no_coef", lambda d: d.pop("coef")),
        ("features_unknown", lambda d: d["features"].__setitem__(0, "colour_of_the_sky")),
        ("metadata_list", lambda d: d.__setitem__("metadata", [1, 2])),
        ("format", lambda d: d.__setitem__("format", "other")),
    ):
        add(cid, "pick_model", pick_case(change), "reject")

    # --- YOLACT ONNX metadata (needs the onnx package of requirements-dev.txt)
    def onnx_case(change):
        def fn(root, out):
            import onnx

            from p2ag.segmentation.yolact.runtime import DEFAULT_MODEL, METADATA_KEY

            model = onnx.load(str(DEFAULT_MODEL))
            entry = next(e for e in model.metadata_props if e.key == METADATA_KEY)
            entry.value = change(entry.value)
            p = root.parent / "model.onnx"
            onnx.save(model, str(p))
            return ["run", "--frames", root, "--out", out, "--segmenter", "yolact", "--model", p, "--no-overlays"]
        return fn

    def set_meta(key, raw):
        def change(text):
            meta = json.loads(text)
            meta[key] = "__RAW__"
            return json.dumps(meta).replace('"__RAW__"', raw)
        return change

    for cid, change in (
        ("score_threshold_abc", set_meta("score_threshold", '"abc"')), ("score_threshold_nan", set_meta("score_threshold", "NaN")),
        ("nms_iou_7", set_meta("nms_iou", "7")), ("mask_threshold_null", set_meta("mask_threshold", "null")),
        ("config_size_huge", lambda t: t.replace('"size": ', '"size": 1' + "0" * 400 + ', "_": ', 1)),
        ("not_json", lambda t: t[: len(t) // 2]), ("config_list", set_meta("config", "[]")),
    ):
        add(cid, "onnx_metadata", onnx_case(change), "reject")

    # --- COCO files given to eval segmentation (the classical segmenter)
    def coco_case(change):
        def fn(root, out):
            from p2ag.io.coco import rle_string_counts  # noqa: F401 - the reader under test

            data = {"images": [{"id": 1, "file_name": "f0.png", "width": 96, "height": 72}],
                    "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [10, 10, 20, 20], "iscrowd": 0,
                                     "area": 300.0, "segmentation": [[10, 10, 30, 10, 30, 30, 10, 30]]}],
                    "categories": [{"id": 1, "name": "ripe"}]}
            text = change(data)
            p = root.parent / "coco.json"
            p.write_text(text if isinstance(text, str) else json.dumps(data))
            return ["eval", "segmentation", "--images", root / "rgb", "--annotations", p, "--segmenter", "classical",
                    "--out", out / "report.json"]
        return fn

    ann = lambda d: d["annotations"][0]  # noqa: E731
    for cid, change, expect in (
        ("valid", lambda d: None, "fine"),
        ("polygon_nan", lambda d: json.dumps(d).replace("[[10, 10, 30", "[[NaN, 10, 30"), "reject"),
        ("polygon_1e30", lambda d: ann(d).__setitem__("segmentation", [[1e30, 10, 30, 10, 30, 1e30]]), "reject"),
        ("polygon_-1e30", lambda d: ann(d).__setitem__("segmentation", [[-1e30, -1e30, 30, 10, 30, 30]]), "reject"),
        ("polygon_strings", lambda d: ann(d).__setitem__("segmentation", [["a", "b", "c", "d", "e", "f"]]), "reject"),
        ("image_id_x", lambda d: ann(d).__setitem__("image_id", "x"), "reject"),
        ("image_id_float", lambda d: ann(d).__setitem__("image_id", 1.5), "reject"),
        ("category_id_null", lambda d: ann(d).__setitem__("category_id", None), "reject"),
        ("no_bbox_no_segmentation", lambda d: (ann(d).pop("bbox"), ann(d).pop("segmentation")) and None, "reject"),
        ("no_height", lambda d: d["images"][0].pop("height"), "reject"),
        ("rle_counts_too_long", lambda d: ann(d).__setitem__("segmentation", {"size": [72, 96], "counts": [0, 999999]}), "reject"),
        ("rle_size_wrong", lambda d: ann(d).__setitem__("segmentation", {"size": [720, 960], "counts": [0, 72 * 96]}), "reject"),
        ("rle_string_garbage", lambda d: ann(d).__setitem__("segmentation", {"size": [72, 96], "counts": "\u00ff\u00fe~~"}), "reject"),
        ("bbox_negative", lambda d: ann(d).__setitem__("bbox", [10, 10, -5, 20]), "reject"),
        ("images_not_list", lambda d: d.__setitem__("images", {"id": 1}), "reject"),
        ("category_id_unknown", lambda d: ann(d).__setitem__("category_id", 7), "reject"),
    ):
        add(cid, "coco_file", coco_case(change), expect)
    return cases


_HELD: list[int] = []  # lock file descriptors held by "another run" (closed by the test)


def release_held() -> None:
    while _HELD:
        os.close(_HELD.pop())


def _rmtree(p: Path) -> None:
    import shutil

    shutil.rmtree(p)


def _jpeg_grey() -> bytes:
    import cv2

    return cv2.imencode(".jpg", np.full((72, 96), 100, np.uint8))[1].tobytes()


def _replace_member(p: Path, name: str, shape: tuple) -> None:
    """Rewrite the .npz ``p`` with member ``name`` replaced by a header declaring ``shape``."""
    import zipfile

    with zipfile.ZipFile(p) as zf:
        members = {i.filename: zf.read(i) for i in zf.infolist() if i.filename != f"{name}.npy"}
    with zipfile.ZipFile(p, "w") as zf:
        for k, v in members.items():
            zf.writestr(k, v)
    write_npz_member(p, name, shape, "<f4", b"\0" * 64)


CASES = _cases()
CLASSES = sorted({c.fault_class for c in CASES})

"""Hostile recordings: mutated copies of a valid ROS 2 bag (and, in test_fuzz_recordings, of a
librealsense recording), each run through ``p2ag run``.

A case is ``Case(id, fault_class, mutate, expect)`` as in :mod:`mutations`: ``mutate(bag, out)``
damages the copy ``bag`` (a ROS 2 sqlite3 bag folder of three small RGB-D frames with /tf) and may
return the arguments to run (default ``run --bag BAG --out OUT --segmenter classical --no-overlays``).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Callable

import numpy as np

from .mutations import SEED, SIZE, Case, flip_bits

RUN = ("--segmenter", "classical", "--no-overlays")


def make_bag(path: Path, n: int = 3) -> Path:
    """A valid bag: ``n`` synthetic RGB-D frames of two fruit, with the arm's /tf (sqlite3 storage)."""
    from p2ag.io.rosbag_write import write_frames_bag
    from p2ag.synthetic import Sphere, render_spheres
    from p2ag.types import CameraIntrinsics

    cam = CameraIntrinsics.from_fov(SIZE[0], SIZE[1], np.deg2rad(58))
    spheres = [Sphere((-0.06, -0.02, 0.45), 0.035, "ripe"), Sphere((0.07, 0.04, 0.55), 0.03, "half_ripe")]
    frames = [render_spheres(spheres, cam, seed=i, name=f"f{i}")[0] for i in range(n)]
    return write_frames_bag(frames, path, storage="sqlite3")


def bag_args(bag: Path, out: Path, *extra) -> list:
    return ["run", "--bag", bag, "--out", out, *RUN, *extra]


def rewrite_bag(bag: Path, tweak: Callable | None = None, extra: Callable | None = None) -> None:
    """Rewrite ``bag`` in place through ``tweak(topic, msg, Msgs) -> msg | None`` (None drops it);
    ``extra(Msgs) -> [(topic, msg, stamp_ns)]`` adds messages."""
    from rosbags.highlevel import AnyReader

    from p2ag.io.ros_msgs import typestore
    from p2ag.io.rosbag_write import BagWriter, Msgs

    tmp = bag.parent / f"{bag.name}.new"
    with AnyReader([bag], default_typestore=typestore()) as reader, BagWriter(tmp, storage="sqlite3") as w:
        m = Msgs(w.ts)
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            msg = tweak(conn.topic, msg, m) if tweak else msg
            if msg is not None:
                w.write(conn.topic, msg, t)
        for topic, msg, t in (extra(m) if extra else []):
            w.write(topic, msg, t)
    shutil.rmtree(bag)
    tmp.rename(bag)


def db3(bag: Path) -> Path:
    return next(bag.glob("*.db3"))


def _set_tf(t=None, q=None, child=None, parent=None, only_static=False):
    """A tweak that replaces every dynamic (or static) transform's numbers or frame names."""
    def tweak(topic, msg, m):
        if topic == ("/tf_static" if only_static else "/tf"):
            for tr in msg.transforms:
                if t is not None:
                    tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z = t
                if q is not None:
                    r = tr.transform.rotation
                    r.x, r.y, r.z, r.w = q
                if child is not None:
                    tr.child_frame_id = child(tr)
                if parent is not None:
                    tr.header.frame_id = parent(tr)
        return msg
    return tweak


def _extra_tf(links):
    """Messages on /tf_static for (parent, child) links, at the bag's first stamp."""
    from p2ag.io.rosbag_write import FIRST_STAMP_NS

    def extra(m):
        T = np.eye(4)
        T[0, 3] = 0.1
        return [("/tf_static", m.tf([(p, c, FIRST_STAMP_NS, T) for p, c in links]), FIRST_STAMP_NS)]
    return extra


def _info(fn):
    def tweak(topic, msg, m):
        if topic.endswith("camera_info"):
            fn(msg)
        return msg
    return tweak


def _image(topic_part, fn):
    def tweak(topic, msg, m):
        if topic_part in topic:
            return fn(msg, m)
        return msg
    return tweak


def _depth_f32(value):
    """Depth as 32FC1 metres: every other row ``value`` (NaN, inf), the rest 0.5 m."""
    def fn(msg, m):
        d = np.full((msg.height, msg.width), value, np.float32)
        d[::2] = 0.5
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        return m.image(stamp, msg.header.frame_id, d.astype("<f4"), "32FC1")
    return fn


def _stamp(sec):
    def tweak(topic, msg, m):
        if hasattr(msg, "header"):
            msg.header.stamp.sec = sec
        return msg
    return tweak


def bag_cases() -> list[Case]:
    rng = np.random.default_rng(SEED)
    cases: list[Case] = []

    def add(cid, cls, fn, expect):
        cases.append(Case(f"{cls}-{cid}", cls, fn, expect))

    # --- the file itself
    for frac in (0.0, 0.05, 0.3, 0.6, 0.9, 0.99):
        def fn(bag, out, frac=frac):
            p = db3(bag)
            p.write_bytes(p.read_bytes()[: int(p.stat().st_size * frac)])
        add(f"db3-{frac}", "bag_truncated", fn, "reject" if frac < 0.9 else "either")
    for k in range(6):
        n, seed = int(rng.choice([1, 16, 256])), int(rng.integers(1 << 31))

        def fn(bag, out, n=n, seed=seed):
            p = db3(bag)
            p.write_bytes(flip_bits(p.read_bytes(), np.random.default_rng(seed), n, start=100))
        add(f"db3-{k}-{n}bits", "bag_bitflip", fn, "either")
    add("missing", "bag_metadata", lambda bag, out: (bag / "metadata.yaml").unlink(), "reject")
    add("empty", "bag_metadata", lambda bag, out: (bag / "metadata.yaml").write_text(""), "reject")
    add("not_yaml", "bag_metadata", lambda bag, out: (bag / "metadata.yaml").write_text("{[: nope"), "reject")
    add("truncated", "bag_metadata", lambda bag, out: (bag / "metadata.yaml").write_text((bag / "metadata.yaml").read_text()[:200]),
        "reject")
    add("no_db3", "bag_metadata", lambda bag, out: db3(bag).unlink(), "reject")
    add("no_messages", "bag_empty", lambda bag, out: rewrite_bag(bag, lambda t, msg, m: None), "reject")
    add("only_tf", "bag_empty", lambda bag, out: rewrite_bag(bag, lambda t, msg, m: msg if t.startswith("/tf") else None), "reject")

    # --- camera intrinsics
    def set_k(index, value):
        def fn(info):
            k = np.array(info.k, dtype=np.float64)
            k[index] = value
            info.k = k
        return fn

    for cid, fn in (("nan", set_k(0, math.nan)), ("zero", set_k(slice(None), 0.0)),
                    ("1e300", set_k(0, 1e300)), ("width_0", lambda i: setattr(i, "width", 0)),
                    ("distortion_unknown", lambda i: (setattr(i, "distortion_model", "my_lens"), setattr(i, "d", np.array([0.1, 0, 0, 0, 0.0])))),
                    ("distortion_nan", lambda i: setattr(i, "d", np.array([math.nan, 0, 0, 0, 0.0]))),
                    ("distortion_huge", lambda i: setattr(i, "d", np.array([1e300, 0, 0, 0, 0.0])))):
        add(cid, "bag_camera_info", lambda bag, out, fn=fn: rewrite_bag(bag, _info(fn)), "either" if cid == "1e300" else "reject")

    # --- images that lie
    for cid, fn in (
        ("step_short", lambda msg, m: setattr(msg, "step", 3) or msg),
        ("height_more", lambda msg, m: setattr(msg, "height", msg.height * 2) or msg),
        ("data_short", lambda msg, m: setattr(msg, "data", np.array(msg.data[:100])) or msg),
        ("encoding_yuv", lambda msg, m: setattr(msg, "encoding", "yuv422") or msg),
        ("encoding_mono16", lambda msg, m: setattr(msg, "encoding", "mono16") or msg),
    ):
        add(cid, "bag_image", lambda bag, out, fn=fn: rewrite_bag(bag, _image("color/image_raw", fn)), "reject")
    add("depth_step_short", "bag_image",
        lambda bag, out: rewrite_bag(bag, _image("depth", lambda msg, m: setattr(msg, "step", 2) or msg)), "reject")
    add("depth_nan", "bag_depth", lambda bag, out: rewrite_bag(bag, _image("depth", _depth_f32(math.nan))), "fine")
    add("depth_inf", "bag_depth", lambda bag, out: rewrite_bag(bag, _image("depth", _depth_f32(math.inf))), "fine")
    def own_frame(msg, m):
        msg.header.frame_id = "camera_depth_optical_frame"
        return msg
    add("depth_own_frame_no_info", "bag_depth", lambda bag, out: rewrite_bag(bag, _image("depth", own_frame)), "reject")
    add("far_future_stamp", "bag_stamp", lambda bag, out: rewrite_bag(bag, _stamp(2**31 - 1)), "fine")

    # --- hostile /tf
    for cid, kw in (("quaternion_nan", dict(q=(math.nan, 0.0, 0.0, 1.0))), ("quaternion_zero", dict(q=(0.0, 0.0, 0.0, 0.0))),
                    ("translation_inf", dict(t=(math.inf, 0.0, 0.0))), ("translation_1e300", dict(t=(0.0, 1e300, 0.0))),
                    ("static_quaternion_nan", dict(q=(math.nan,) * 4, only_static=True))):
        add(cid, "bag_tf", lambda bag, out, kw=kw: rewrite_bag(bag, _set_tf(**kw)), "fine")
    add("child_is_parent", "bag_tf", lambda bag, out: rewrite_bag(bag, _set_tf(child=lambda tr: tr.header.frame_id)), "fine")
    add("static_child_is_parent", "bag_tf",
        lambda bag, out: rewrite_bag(bag, _set_tf(child=lambda tr: tr.header.frame_id, only_static=True)), "fine")
    for length in (2, 3, 5):  # the optical frame's parent is loop1, ..., whose parent is the optical frame
        ring = ["camera_color_optical_frame"] + [f"loop{i}" for i in range(1, length)]
        links = [(ring[(i + 1) % length], ring[i]) for i in range(length)]
        add(f"cycle_{length}", "bag_tf_cycle", lambda bag, out, links=links: _cycle(bag, links), "reject")
    return cases


def _cycle(bag: Path, links) -> None:
    """Replace the static camera_link -> optical link by a cycle through the optical frame."""
    def tweak(topic, msg, m):
        return None if topic == "/tf_static" else msg
    rewrite_bag(bag, tweak, _extra_tf(links))


BAG_CASES = bag_cases()


# ----------------------------------------------------------------------------- librealsense recordings
def rs_cases() -> list[Case]:
    """Mutated copies of a librealsense .db3 recording (each case run in a process of its own: a fault
    inside librealsense must not take the test run with it)."""
    rng = np.random.default_rng(SEED + 1)
    cases: list[Case] = []

    def add(cid, cls, fn, expect):
        cases.append(Case(f"{cls}-{cid}", cls, fn, expect))

    for frac in (0.0, 0.01, 0.2, 0.5, 0.8, 0.97):
        def fn(rec, out, frac=frac):
            rec.write_bytes(rec.read_bytes()[: int(rec.stat().st_size * frac)])
        add(f"{frac}", "rs_truncated", fn, "reject" if frac < 0.9 else "either")
    for k in range(4):
        n, seed = int(rng.choice([4, 64, 1024])), int(rng.integers(1 << 31))

        def fn(rec, out, n=n, seed=seed):
            rec.write_bytes(flip_bits(rec.read_bytes(), np.random.default_rng(seed), n, start=100))
        add(f"{k}-{n}bits", "rs_bitflip", fn, "either")

    def other_device(rec, out):
        bag = make_bag(rec.parent / "ros2_bag")
        rec.write_bytes(db3(bag).read_bytes())
    add("ros2_bag_of_another_recorder", "rs_other", other_device, "reject")
    add("text", "rs_other", lambda rec, out: rec.write_text("hello"), "reject")
    add("empty", "rs_other", lambda rec, out: rec.write_bytes(b""), "reject")

    def sql(statement):
        def fn(rec, out):
            import sqlite3

            with sqlite3.connect(rec) as db:
                db.execute(statement)
        return fn
    add("no_depth_messages", "rs_stream", sql("DELETE FROM messages WHERE topic_id IN (SELECT id FROM topics WHERE name LIKE "
                                              "'%Depth_0/image/data%')"), "either")
    add("no_colour_topic", "rs_stream", sql("DELETE FROM topics WHERE name LIKE '%Color_0%'"), "either")
    add("no_messages", "rs_stream", sql("DELETE FROM messages"), "reject")
    return cases


RS_CASES = rs_cases()

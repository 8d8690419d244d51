"""``--foxglove``: a WebSocket client on the loopback subscribes to every topic and decodes what arrives."""

from __future__ import annotations

import asyncio
import base64
import json
import os
import socket
import struct
import threading
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("foxglove", reason="the live view needs foxglove-sdk (pip install 'p2ag[foxglove]')")
websockets = pytest.importorskip("websockets", reason="the test client needs the websockets package")

from p2ag.errors import InputError  # noqa: E402
from p2ag.io.foxglove_live import TOPICS, FoxgloveLive, parse_address  # noqa: E402
from p2ag.types import FruitObservation  # noqa: E402


def decoder(channel: dict):
    """A protobuf message class from an advertised channel's schema (a base64 FileDescriptorSet)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    assert channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf"
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


async def _client(url: str, publish, want: set[str], timeout: float = 20.0) -> dict[str, list]:
    got: dict[str, list] = {}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=timeout) as ws:
        channels: dict[int, dict] = {}
        while not want <= {c["topic"] for c in channels.values()}:
            msg = json.loads(await asyncio.wait_for(ws.recv(), timeout))
            if msg.get("op") == "advertise":
                channels.update({c["id"]: c for c in msg["channels"]})
        subs = {i + 1: c for i, c in enumerate(channels.values())}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": s, "channelId": c["id"]} for s, c in subs.items()]}))
        await asyncio.sleep(0.3)
        await asyncio.get_running_loop().run_in_executor(None, publish)
        while not want <= set(got):
            data = await asyncio.wait_for(ws.recv(), timeout)
            if isinstance(data, bytes) and data[0] == 1:
                sub, _log_time = struct.unpack_from("<IQ", data, 1)
                ch = subs[sub]
                got.setdefault(ch["topic"], []).append(decoder(ch).FromString(data[13:]))
    return got


def test_parse_address():
    assert parse_address("8765") == ("127.0.0.1", 8765)
    assert parse_address("127.0.0.5:9000") == ("127.0.0.5", 9000)  # a given host is used as given
    assert parse_address("[::1]:9000") == ("::1", 9000)
    for bad in ("x", "70000", "host:"):
        with pytest.raises(InputError, match="`foxglove` "):
            parse_address(bad)


def _own_remote_addresses() -> set[str]:
    """Remote IPv4/IPv6 addresses of this process's TCP and UDP sockets (from /proc)."""
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            link = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    remote = set()
    for table in ("tcp", "tcp6", "udp", "udp6"):
        path = Path(f"/proc/self/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            parts = line.split()
            if parts[9] in inodes:
                remote.add(parts[2].split(":")[0])
    return remote


def test_a_loopback_client_receives_every_topic_and_decodes_it():
    from p2ag.synthetic import example_scene

    frame, _, _ = example_scene(seed=0, width=160, height=120)
    obs = FruitObservation(id=0, view="f", bbox_xyxy=np.array([1, 2, 30, 40], np.float32), score=0.9, area_px=100.0,
                           centroid_px=np.array([10.0, 20.0]))
    obs.xyz_camera_m, obs.xyz_base_m, obs.width_m, obs.label = np.array([0.1, 0.0, 0.5]), np.array([0.6, -0.1, 0.8]), 0.05, "ripe"
    live = FoxgloveLive(port=0, base_frame="base_link")
    try:
        assert live.host == "127.0.0.1" and live.port > 0

        def publish():
            live.add(frame, [obs], frame.rgb, {"stamp_ns": 1_700_000_000_000_000_000, "frame_id": "cam"})
            live.publish_map([obs], [np.eye(4)])

        before = _own_remote_addresses()
        got = asyncio.run(_client(live.url, publish, set(TOPICS)))
        after = _own_remote_addresses()
    finally:
        live.close()
    assert set(got) == set(TOPICS)
    img = got["/p2ag/overlay"][0]
    assert img.format == "jpeg" and img.data[:2] == b"\xff\xd8" and img.frame_id == "cam"
    det = got["/p2ag/detections"][0]
    sphere = det.entities[0].spheres[0]
    assert det.entities[0].frame_id == "base_link"
    np.testing.assert_allclose([sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z], [0.6, -0.1, 0.8])
    assert det.entities[0].texts[0].text == "ripe"
    tf = got["/tf"][0].transforms[0]
    assert (tf.parent_frame_id, tf.child_frame_id) == ("base_link", "cam")
    np.testing.assert_allclose([tf.translation.x, tf.translation.y, tf.translation.z], frame.T_base_cam[:3, 3])
    assert got["/p2ag/map"][0].entities and len(got["/p2ag/grasp"][0].poses) == 1
    loopback = {"0100007F", "00000000", "00000000000000000000000000000000", "0000000000000000FFFF00000100007F",
                "00000000000000000000000001000000"}
    assert (before | after) <= loopback, f"sockets to elsewhere: {(before | after) - loopback}"


def test_a_port_in_use_is_one_line():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        with pytest.raises(InputError, match="cannot serve there"):
            FoxgloveLive(port=s.getsockname()[1])


def test_run_serves_the_live_view(tmp_path, capfd):
    from p2ag.cli import main
    from tests.fuzz.mutations import make_folder

    frames = make_folder(tmp_path / "frames", names=("a", "b"), jpeg=None)
    try:
        main(["run", "--frames", str(frames), "--out", str(tmp_path / "out"), "--segmenter", "classical", "--no-classifier",
              "--foxglove", "127.0.0.1:0"])
    except SystemExit as exc:
        assert not exc.code, capfd.readouterr().err
    err = capfd.readouterr().err
    assert "note: Foxglove live view at ws://127.0.0.1:" in err
    assert json.loads((tmp_path / "out" / "run.json").read_text())["status"] == "complete"


def test_a_demo_cycle_is_published():
    from types import SimpleNamespace

    from p2ag.synthetic import example_scene

    frame, _, _ = example_scene(seed=1, width=160, height=120)
    fruit = SimpleNamespace(id=3, center_base_m=np.array([0.6, 0.0, 0.9]), radius_m=0.03, label="ripe", label_probs={"ripe": 0.9})
    look = SimpleNamespace(captures=[SimpleNamespace(name="left", frame=frame, observations=[])],
                           semantic_map=SimpleNamespace(fruits=lambda: [fruit]))
    plan = SimpleNamespace(T_base_pregrasp=np.eye(4), T_base_grasp=np.eye(4))
    live = FoxgloveLive(port=0)
    try:
        got = asyncio.run(_client(live.url, lambda: live.log_cycle(look, plan), {"/p2ag/map", "/p2ag/grasp", "/p2ag/overlay"}))
    finally:
        live.close()
    assert got["/p2ag/map"][0].entities[0].id == "map-3"
    assert len(got["/p2ag/grasp"][0].poses) == 2

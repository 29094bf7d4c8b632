"""`python -m pipeline.commands.stream` and its UDP client: the streamed BVH equals
`pipeline.commands.generate`'s, figures are printed,
poses arrive over 127.0.0.1 complete and in order, non-loopback targets are refused in one line."""
from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pipeline.commands import stream, stream_client
from pipeline.commands.generate import main as generate_main
from pipeline.generation import pose_packets as pk
from pipeline.motion import bvh as bvh_mod

from tests.generation.conftest import write_speech

ROOT = Path(__file__).resolve().parents[2]
KEYS = ("frames", "chunk_ms", "lookahead_ms", "latency_ms_p50", "latency_ms_p90", "latency_ms_p99",
        "latency_ms_max", "realtime_factor")


def _figures(text: str) -> dict[str, float]:
    return {k: float(v) for k, v in (line.split("=", 1) for line in text.strip().splitlines())}


def _args(ws, out, *extra):
    return [f"checkpoint={ws.checkpoint}", f"speech={ws.talk}", f"style={ws.happy}", f"out={out}", "seed=5",
            "threads=1", *extra]


def test_stream_cli_equals_generate_and_prints_figures(ws, tmp_path, capsys):
    stream.main(_args(ws, tmp_path / "s.bvh", "chunk_ms=20"))
    figs = _figures(capsys.readouterr().out)
    assert set(figs) == set(KEYS)
    assert figs["lookahead_ms"] == pytest.approx(287.5) and figs["chunk_ms"] == pytest.approx(20)
    assert figs["realtime_factor"] > 0 and figs["latency_ms_p50"] <= figs["latency_ms_p99"]
    generate_main(_args(ws, tmp_path / "g.bvh"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.bvh", "g.npy", "g.wav", "s.bvh", "s.npy", "s.wav"]
    a, b = bvh_mod.read_bvh(tmp_path / "s.bvh"), bvh_mod.read_bvh(tmp_path / "g.bvh")
    assert a.n_frames == b.n_frames == figs["frames"] == 180
    np.testing.assert_allclose(a.motion, b.motion, atol=1e-3)  # cm and degrees, 6 decimals in the file
    np.testing.assert_allclose(np.load(tmp_path / "s.npy"), np.load(tmp_path / "g.npy"), atol=1e-6)


def test_stream_sends_every_pose_over_loopback_udp(ws, tmp_path, capsys):
    sock = stream_client.open_socket("udp://127.0.0.1:0")
    port = sock.getsockname()[1]
    box = {}

    def listen():
        try:
            box["got"] = stream_client.receive(sock, timeout_s=30.0)
        finally:
            sock.close()

    th = threading.Thread(target=listen, daemon=True)
    th.start()
    stream.main(_args(ws, tmp_path / "s.bvh", "chunk_ms=50", f"send=udp://127.0.0.1:{port}"))
    th.join(timeout=40)
    assert not th.is_alive()
    got = box["got"]
    figs = _figures(capsys.readouterr().out)
    assert got.expected == figs["frames"] == len(got.frames) == 180
    assert not got.missing and got.reordered == 0 and got.duplicates == 0
    assert got.skeleton["names"][0] == "Hips" and got.skeleton["lookahead_ms"] == pytest.approx(287.5)
    t_audio = [got.frames[f].t_audio for f in range(180)]
    np.testing.assert_allclose(np.diff(t_audio), 1 / 60)
    received = stream_client.to_bvh(got)
    written = bvh_mod.read_bvh(tmp_path / "s.bvh")
    assert received.channels == written.channels
    np.testing.assert_allclose(received.motion, written.motion, atol=1e-3)  # float32 on the wire


def test_client_command_writes_the_received_bvh(ws, tmp_path, capsys):
    probe = stream_client.open_socket("udp://127.0.0.1:0")
    port = probe.getsockname()[1]
    probe.close()
    out = tmp_path / "received.bvh"
    th = threading.Thread(target=stream_client.main,
                          args=([f"listen=udp://127.0.0.1:{port}", f"out={out}", "timeout_s=30"],), daemon=True)
    th.start()
    time.sleep(0.5)  # the client binds first
    stream.main(_args(ws, tmp_path / "s.bvh", "chunk_ms=100", f"send=udp://localhost:{port}"))
    th.join(timeout=40)
    assert not th.is_alive()
    printed = capsys.readouterr().out
    assert "missing=0" in printed and "end_received=True" in printed
    assert bvh_mod.read_bvh(out).n_frames == 180


def test_stream_cli_transition_with_frame_ranges_equals_generate(ws, tmp_path, capsys):
    extra = ("style=[" + f"{ws.happy},{ws.sad}" + "]", "transitions=[0,1.5]", "blend_seconds=0.5",
             'frames=["0 150","20 170"]', "temperature=0.7")
    stream.main(_args(ws, tmp_path / "s.bvh", "chunk_ms=30", *extra))  # the later style= wins
    generate_main(_args(ws, tmp_path / "g.bvh", *extra))
    a, b = bvh_mod.read_bvh(tmp_path / "s.bvh"), bvh_mod.read_bvh(tmp_path / "g.bvh")
    np.testing.assert_allclose(a.motion, b.motion, atol=1e-3)
    track = np.load(tmp_path / "s.npy")
    assert track.shape == (180, ws.model.style_dim) and np.abs(track[-1] - track[0]).max() > 1e-3  # a transition
    np.testing.assert_allclose(track, np.load(tmp_path / "g.npy"), atol=1e-6)


def test_realtime_feeds_at_playback_speed(ws, tmp_path, capsys):
    audio = write_speech(tmp_path / "one.wav", 1.0, 2)
    t = time.perf_counter()
    stream.main([f"checkpoint={ws.checkpoint}", f"speech={audio}", f"style={ws.happy}", f"out={tmp_path / 'r.bvh'}",
                 "realtime=true", "chunk_ms=100", "threads=1"])
    assert time.perf_counter() - t >= 0.95  # one second of audio takes a second
    assert _figures(capsys.readouterr().out)["frames"] == 60


def test_non_loopback_target_is_one_line_exit_2_and_no_output(ws, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-m", "pipeline.commands.stream",
                           *_args(ws, tmp_path / "o.bvh", "send=udp://8.8.8.8:9000")],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "loopback addresses only" in lines[0], proc.stderr
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("send,match", [("udp://example.com:9000", "loopback addresses only"),
                                        ("udp://[::1]:9000", None), ("udp://127.0.0.2:9000", None),
                                        ("tcp://127.0.0.1:9000", "udp://"), ("udp://127.0.0.1", "needs a port")])
def test_send_targets(send, match):
    if match is None:
        assert pk.loopback_target(send)[1] == 9000
    else:
        with pytest.raises(Exception, match=match):
            pk.loopback_target(send)


def test_bad_options_are_user_errors(ws, tmp_path, capsys):
    for extra, match in (("chunk_ms=0", "chunk_ms"), ("loudness=loud", "loudness"), ("samples=2", "one take")):
        with pytest.raises(SystemExit) as exc:
            stream.main(_args(ws, tmp_path / "o.bvh", extra))
        assert exc.value.code == 2
        assert match in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_client_refuses_foreign_datagrams_and_times_out():
    sock = stream_client.open_socket("udp://127.0.0.1:0")
    port = sock.getsockname()[1]
    tx = pk.Sender(f"udp://127.0.0.1:{port}")
    with sock:
        with pytest.raises(Exception, match="no stream arrived"):
            stream_client.receive(sock, timeout_s=0.2)
        tx.send(b"hello, not a pose")
        with pytest.raises(Exception, match="bad datagram"):
            stream_client.receive(sock, timeout_s=2.0)
        tx.send(pk.frame_packet(0, 0.0, 0.0, np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros((2, 4))))
        with pytest.raises(Exception, match="before the skeleton"):
            stream_client.receive(sock, timeout_s=2.0)
    tx.close()

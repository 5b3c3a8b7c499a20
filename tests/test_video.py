"""harness.render.video: MP4/GIF writing through ffmpeg and probing."""

from __future__ import annotations

import hashlib
import subprocess
from collections.abc import Iterator
from fractions import Fraction
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

from harness.errors import InputError
from harness.render.images import to_srgb8
from harness.render.video import VideoInfo, video_info, write_gif, write_mp4


def gradients(n: int = 24, h: int = 48, w: int = 64) -> Iterator[np.ndarray]:
    """n linear RGB frames: horizontal red ramp, vertical green ramp, blue over time."""
    x = np.linspace(0.0, 1.0, w, dtype=np.float32)
    y = np.linspace(0.0, 1.0, h, dtype=np.float32)
    for t in range(n):
        f = np.empty((h, w, 3), np.float32)
        f[..., 0] = x[None, :]
        f[..., 1] = y[:, None]
        f[..., 2] = t / max(n - 1, 1)
        yield f


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def decode(path: Path) -> np.ndarray:
    """All frames as (T,H,W,3) uint8 RGB, decoded by ffmpeg (its default YUV->RGB)."""
    info = video_info(path)
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-nostdin", "-i", str(path)]
    cmd += ["-f", "rawvideo", "-pix_fmt", "rgb24", "-"]
    raw = subprocess.run(cmd, capture_output=True, check=True).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, info.height, info.width, 3)


def test_mp4_info(tmp_path: Path) -> None:
    path = tmp_path / "clip.mp4"
    assert write_mp4(path, gradients(24), fps=24) == 24
    info = video_info(path)
    assert info == VideoInfo(
        n_frames=24, width=64, height=48, fps=24.0, codec="h264", pix_fmt="yuv420p"
    )
    assert b"moov" in path.read_bytes()[:200]  # +faststart: index before the media data
    assert not [p for p in tmp_path.iterdir() if p.name != "clip.mp4"]  # no temp files left


def test_mp4_fps_and_streaming(tmp_path: Path) -> None:
    path = tmp_path / "ntsc.mp4"
    consumed = []

    def frames() -> Iterator[np.ndarray]:
        for i, f in enumerate(gradients(7, 16, 16)):
            consumed.append(i)
            yield f

    assert write_mp4(path, frames(), fps=Fraction(30000, 1001), preset="ultrafast") == 7
    info = video_info(path)
    assert info.n_frames == 7
    assert info.fps == pytest.approx(30000 / 1001, rel=1e-9)
    assert consumed == list(range(7))


def test_mp4_colours(tmp_path: Path) -> None:
    # A flat colour survives BT.709 limited-range 4:2:0 within a few 8-bit levels
    # (decoding it as BT.601 instead is off by 7 levels).
    colour = np.array([0.05, 0.3, 0.8], np.float32)
    frame = np.broadcast_to(colour, (32, 32, 3))
    path = tmp_path / "flat.mp4"
    write_mp4(path, [frame] * 3)
    got = decode(path)
    assert len(got) == 3
    want = to_srgb8(frame).astype(int)
    assert np.abs(got[1].astype(int) - want).max() <= 3


def test_mp4_rgba_uint8_and_background(tmp_path: Path) -> None:
    rgba = np.zeros((16, 16, 4), np.float32)  # fully transparent: the background shows
    path = tmp_path / "bg.mp4"
    write_mp4(path, [rgba, rgba], background=(0.0, 0.0, 0.0))
    assert decode(path)[0].max() <= 20  # black (limited-range rounding)
    write_mp4(path, [rgba, rgba])  # default white
    assert decode(path)[0].min() >= 235
    u8 = np.full((16, 16, 3), 200, np.uint8)
    write_mp4(path, [u8, u8.copy()])
    assert np.abs(decode(path)[0].astype(int) - 200).max() <= 3


def test_mp4_odd_size_padded(tmp_path: Path) -> None:
    path = tmp_path / "odd.mp4"
    write_mp4(path, gradients(5, 47, 63))
    info = video_info(path)
    assert (info.width, info.height, info.n_frames) == (64, 48, 5)
    f = decode(path)[0].astype(int)
    # the padding repeats the last column/row
    assert np.abs(f[:, -1] - f[:, -2]).max() <= 4
    assert np.abs(f[-1] - f[-2]).max() <= 4


def test_mp4_deterministic(tmp_path: Path) -> None:
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    write_mp4(a, gradients(12))
    write_mp4(b, gradients(12))
    assert sha256(a) == sha256(b)
    write_mp4(b, gradients(12), crf=30)
    assert sha256(a) != sha256(b)


def test_gif(tmp_path: Path) -> None:
    a, b = tmp_path / "a.gif", tmp_path / "b.gif"
    assert write_gif(a, gradients(24, 33, 41), fps=12) == 24
    info = video_info(a)
    assert (info.n_frames, info.width, info.height, info.codec) == (24, 41, 33, "gif")
    assert info.fps == pytest.approx(12.0)
    assert a.read_bytes()[:6] == b"GIF89a"
    assert b"NETSCAPE2.0" in a.read_bytes()  # loop=0: loops forever
    write_gif(b, gradients(24, 33, 41), fps=12)
    assert sha256(a) == sha256(b)
    write_gif(b, gradients(24, 33, 41), fps=12, loop=-1)
    assert b"NETSCAPE2.0" not in b.read_bytes()


def test_write_errors(tmp_path: Path) -> None:
    path = tmp_path / "bad.mp4"
    with pytest.raises(ValueError, match="no frames"):
        write_mp4(path, [])
    with pytest.raises(ValueError, match="no frames"):
        write_gif(tmp_path / "bad.gif", iter([]))
    frames = [*gradients(3, 16, 16), np.zeros((16, 18, 3), np.float32)]
    with pytest.raises(ValueError, match="frame 3 is 18x16"):
        write_mp4(path, frames)
    with pytest.raises(ValueError, match="frame 1 is 18x16"):
        write_gif(tmp_path / "bad.gif", frames[2:])
    for fps in (0, -1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="fps"):
            write_mp4(path, gradients(2), fps=fps)
    with pytest.raises(ValueError, match="fps"):
        write_gif(tmp_path / "bad.gif", gradients(2), fps=0)
    with pytest.raises(ValueError, match="preset"):
        write_mp4(path, gradients(2), preset="quick")
    with pytest.raises(ValueError, match="crf"):
        write_mp4(path, gradients(2), crf=60)
    with pytest.raises(ValueError, match="frame 0"):
        write_mp4(path, [np.zeros((8, 8, 3), np.int32)])
    with pytest.raises(ValueError, match="frame 1: image has"):
        write_mp4(path, [np.zeros((8, 8, 3), np.float32), np.full((8, 8, 3), np.nan, np.float32)])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_mp4(tmp_path / "nodir" / "x.mp4", gradients(2))
    assert list(tmp_path.iterdir()) == []  # nothing written, no temp files left


def test_video_info_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"missing\.mp4: no such file"):
        video_info(tmp_path / "missing.mp4")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"\x00junk" * 100)
    with pytest.raises(InputError, match=r"junk\.mp4: not a readable video"):
        video_info(junk)

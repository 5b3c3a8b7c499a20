"""MP4 and GIF output through the ffmpeg binary that ships with ``imageio-ffmpeg``.

Frames are streamed to ffmpeg's standard input as raw 8-bit sRGB, one at a time, so a
video of any length is written without holding its frames in memory (the GIF palette pass
makes ffmpeg itself keep the frames until the end). Each file is written under a temporary
name in the destination folder and renamed when ffmpeg succeeds, so a failed or
interrupted write leaves no partial file behind.

Conventions
-----------
* **Frames** are ``(H,W,C)`` float arrays of linear values (C in {1,3,4}), converted with
  :func:`harness.render.images.to_srgb8`; RGBA (premultiplied alpha) is composited over
  ``background`` (linear RGB, white by default). ``(H,W,3)`` uint8 arrays are taken as
  sRGB already. All frames must have the same height and width.
* **MP4**: H.264 (libx264), ``yuv420p``, constant frame rate, ``-movflags +faststart``.
  RGB is converted to limited-range BT.709 Y'CbCr and the stream is tagged BT.709
  primaries and matrix with the sRGB transfer curve. ``yuv420p`` needs even dimensions:
  an odd width or height is made even by repeating the last column or row (one pixel;
  the edge colour avoids a coloured seam after chroma subsampling).
* **GIF**: one ffmpeg filter graph, ``split → palettegen → paletteuse``: one 256-colour
  palette for the whole clip, built from all frames, with the default sierra2_4a error
  diffusion dither. GIF frame delays are whole centiseconds; ffmpeg spreads the rounding
  over frames so that the mean rate is ``fps`` (12 fps gives delays of 8, 8, 9, ... cs).
* **Lossless** (:func:`write_lossless`): the 8-bit sRGB frames exactly, as RGB H.264
  (libx264rgb, ``-qp 0``) in Matroska, for a later composition (:func:`read_frames` gives
  them back bit for bit); not for viewers (few players decode RGB H.264).
* **Determinism**: identical frames and options give byte-identical files. ffmpeg runs
  with ``-fflags +bitexact -flags:v +bitexact -map_metadata -1`` (no version strings or
  creation times in the container), bit-exact swscale conversion, one filter thread and a
  fixed x264 thread count (``threads``, default 1: x264's output depends on the number of
  threads, so it must not follow the machine's core count). The libx264 build string in
  the H.264 stream still names the x264 version, so other ffmpeg builds give other bytes.
"""

from __future__ import annotations

import contextlib
import logging
import math
import numbers
import os
import re
import secrets
import subprocess
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from fractions import Fraction
from pathlib import Path
from typing import IO, NamedTuple

import imageio_ffmpeg  # type: ignore[import-untyped]
import numpy as np
from numpy.typing import ArrayLike, NDArray

from harness.errors import InputError
from harness.render.images import to_srgb8

__all__ = [
    "X264_PRESETS",
    "VideoInfo",
    "read_frames",
    "video_info",
    "write_gif",
    "write_lossless",
    "write_mp4",
]

log = logging.getLogger(__name__)

PathLike = str | os.PathLike[str]

X264_PRESETS = (
    "ultrafast",
    "superfast",
    "veryfast",
    "faster",
    "fast",
    "medium",
    "slow",
    "slower",
    "veryslow",
    "placebo",
)

#: Bit-exact RGB → limited-range BT.709 4:2:0, tagged sRGB transfer / BT.709 primaries.
_MP4_FILTER = (
    "setparams=color_primaries=bt709:color_trc=iec61966-2-1:colorspace=gbr:range=pc,"
    "scale=out_color_matrix=bt709:out_range=tv:flags=accurate_rnd+full_chroma_int+bitexact,"
    "format=yuv420p"
)
_GIF_FILTER = (
    "[0:v]split[a][b];[a]palettegen=stats_mode=full:reserve_transparent=0[p];"
    "[b][p]paletteuse=dither=sierra2_4a"
)
_BITEXACT = ["-fflags", "+bitexact", "-flags:v", "+bitexact", "-map_metadata", "-1"]


def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary bundled with imageio-ffmpeg."""
    return str(imageio_ffmpeg.get_ffmpeg_exe())


# --------------------------------------------------------------------------- frames


def _frame_rate(fps: float | Fraction) -> Fraction:
    """``fps`` as an exact rational (29.97 → 2997/100), or ValueError."""
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real):
        raise ValueError(f"fps must be a number, got {fps!r}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive finite number, got {fps!r}")
    exact = fps if isinstance(fps, numbers.Rational) else float(fps)
    return Fraction(exact).limit_denominator(1_000_000)


def _rgb8(frame: ArrayLike, index: int, background: Sequence[float]) -> NDArray[np.uint8]:
    """One frame as (H,W,3) uint8 sRGB, or a ValueError naming the frame index."""
    a = np.asarray(frame)
    if a.dtype == np.uint8:
        if a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f"frame {index}: uint8 frames must be (H,W,3) sRGB, got {a.shape}")
        return a
    if a.dtype.kind != "f":
        raise ValueError(
            f"frame {index}: expected float linear or uint8 sRGB values, got dtype {a.dtype}"
        )
    try:
        q = to_srgb8(a, background=background)
    except ValueError as err:
        raise ValueError(f"frame {index}: {err}") from None
    return np.repeat(q, 3, axis=2) if q.shape[2] == 1 else q


def _pad_even(q: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Repeat the last row/column so both dimensions are even."""
    h, w = q.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return q
    return np.pad(q, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


def _tail(stream: IO[bytes]) -> str:
    stream.seek(0)
    lines = stream.read().decode(errors="replace").strip().splitlines()
    return " | ".join(lines[-5:]) if lines else "no message"


def _encode(
    path: PathLike,
    frames: Iterable[ArrayLike],
    *,
    rate: Fraction,
    background: Sequence[float],
    out_args: list[str],
    even: bool,
    kind: str,
) -> int:
    """Stream frames to ffmpeg writing ``path``; returns the number of frames written."""
    dest = Path(path)
    if not dest.parent.is_dir():
        raise FileNotFoundError(f"{dest}: folder {dest.parent} does not exist")
    it = iter(frames)
    first = next(it, None)
    if first is None:
        raise ValueError(f"{dest}: no frames to write")
    q = _rgb8(first, 0, background)
    size = q.shape[:2]
    if even:
        q = _pad_even(q)
    h, w = q.shape[:2]
    tmp_name = str(dest.parent / f".{dest.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    cmd = [
        ffmpeg_exe(),
        "-hide_banner",
        "-loglevel",
        "error",
        "-y",
        "-filter_threads",
        "1",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-s",
        f"{w}x{h}",
        "-framerate",
        f"{rate.numerator}/{rate.denominator}",
        "-i",
        "pipe:0",
        *out_args,
        *_BITEXACT,
        tmp_name,
    ]
    log.debug("ffmpeg: %s", " ".join(cmd))
    n = 0
    ok = False
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=err)
        assert proc.stdin is not None
        try:
            try:
                proc.stdin.write(q.tobytes())
                n = 1
                for i, frame in enumerate(it, start=1):
                    f = _rgb8(frame, i, background)
                    if f.shape[:2] != size:
                        raise ValueError(
                            f"{dest}: frame {i} is {f.shape[1]}x{f.shape[0]} (WxH), "
                            f"frame 0 is {size[1]}x{size[0]}"
                        )
                    proc.stdin.write((_pad_even(f) if even else f).tobytes())
                    n += 1
                proc.stdin.close()
            except BrokenPipeError:
                proc.wait()
                raise RuntimeError(f"{dest}: ffmpeg stopped early: {_tail(err)}") from None
            except ValueError:
                proc.kill()
                raise
            rc = proc.wait()
            if rc != 0:
                raise RuntimeError(f"{dest}: ffmpeg failed (exit {rc}): {_tail(err)}")
            os.replace(tmp_name, dest)
            ok = True
        finally:
            if proc.poll() is None:
                proc.kill()
            with contextlib.suppress(OSError):  # a killed ffmpeg: unflushed bytes may remain
                proc.stdin.close()
            proc.wait()
            if not ok and os.path.exists(tmp_name):
                os.remove(tmp_name)
    log.info("wrote %s %s: %d frames, %dx%d, %s fps", kind, dest, n, w, h, rate)
    return n


def write_mp4(
    path: PathLike,
    frames: Iterable[ArrayLike],
    *,
    fps: float | Fraction = 24,
    crf: float = 18,
    preset: str = "medium",
    background: Sequence[float] = (1.0, 1.0, 1.0),
    threads: int = 1,
) -> int:
    """Write frames as an H.264 MP4 (yuv420p, constant frame rate, faststart).

    Parameters
    ----------
    path : str or PathLike
        Output file; its folder must exist.
    frames : iterable of (H,W,C) float arrays (linear, C in {1,3,4}) or (H,W,3) uint8 (sRGB)
        Consumed one at a time (a generator is fine). All must share H and W.
    fps : float or Fraction
        Frame rate, > 0 (29.97 is stored as 2997/100; pass ``Fraction(30000, 1001)`` for NTSC).
    crf : float
        x264 constant rate factor, 0 (lossless luma) to 51; 18 is visually near-lossless.
    preset : str
        x264 speed/size preset, one of :data:`X264_PRESETS`.
    background : (3,) floats
        Linear RGB that RGBA frames are composited over.
    threads : int
        x264 encoder threads, >= 1. The bytes written depend on this number (not on the
        machine), so keep it fixed where files are compared.

    Returns
    -------
    int
        Number of frames written.

    Raises
    ------
    ValueError
        No frames, a frame of another size (its index is named), a bad frame, or a bad option.
    RuntimeError
        ffmpeg failed (its last messages are included).

    Notes
    -----
    Odd widths or heights are padded to even by repeating the last column or row, so the
    video can be one pixel larger than the frames.
    """
    rate = _frame_rate(fps)
    if isinstance(crf, bool) or not (isinstance(crf, numbers.Real) and 0 <= crf <= 51):
        raise ValueError(f"crf must be a number in [0, 51], got {crf!r}")
    if preset not in X264_PRESETS:
        raise ValueError(f"preset must be one of {', '.join(X264_PRESETS)}; got {preset!r}")
    if not (isinstance(threads, int) and threads >= 1):
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    out_args = [
        "-vf",
        _MP4_FILTER,
        "-c:v",
        "libx264",
        "-preset",
        preset,
        "-crf",
        f"{float(crf):g}",
        "-threads",
        str(threads),
        "-pix_fmt",
        "yuv420p",
        "-fps_mode",
        "cfr",
        "-movflags",
        "+faststart",
        "-f",
        "mp4",
    ]
    return _encode(
        path, frames, rate=rate, background=background, out_args=out_args, even=True, kind="mp4"
    )


def write_gif(
    path: PathLike,
    frames: Iterable[ArrayLike],
    *,
    fps: float | Fraction = 12,
    loop: int = 0,
    background: Sequence[float] = (1.0, 1.0, 1.0),
) -> int:
    """Write frames as an animated GIF with one palette built from all frames.

    Parameters
    ----------
    path : str or PathLike
        Output file; its folder must exist.
    frames : iterable of (H,W,C) float arrays (linear, C in {1,3,4}) or (H,W,3) uint8 (sRGB)
        All must share H and W (odd sizes are fine: no padding).
    fps : float or Fraction
        Mean frame rate, > 0 (delays are whole centiseconds, see the module docstring).
    loop : int
        0 loops forever, -1 plays once, N > 0 repeats N more times.
    background : (3,) floats
        Linear RGB that RGBA frames are composited over (GIFs are written opaque).

    Returns
    -------
    int
        Number of frames written.

    Raises
    ------
    ValueError
        No frames, a frame of another size (its index is named), a bad frame, or a bad option.
    RuntimeError
        ffmpeg failed.
    """
    rate = _frame_rate(fps)
    if isinstance(loop, bool) or not isinstance(loop, int) or loop < -1:
        raise ValueError(f"loop must be an integer >= -1, got {loop!r}")
    out_args = ["-filter_complex", _GIF_FILTER, "-loop", str(loop), "-f", "gif"]
    return _encode(
        path, frames, rate=rate, background=background, out_args=out_args, even=False, kind="gif"
    )


def write_lossless(
    path: PathLike,
    frames: Iterable[ArrayLike],
    *,
    fps: float | Fraction = 24,
    background: Sequence[float] = (1.0, 1.0, 1.0),
) -> int:
    """Write frames losslessly: the 8-bit sRGB values :func:`write_mp4` would encode,
    exactly, as RGB H.264 (libx264rgb, ``-qp 0``, ultrafast, one thread) in Matroska.

    Parameters
    ----------
    path : str or PathLike
        Output file (``.mkv``); its folder must exist.
    frames : iterable of (H,W,C) float arrays (linear, C in {1,3,4}) or (H,W,3) uint8 (sRGB)
        All must share H and W (odd sizes are kept: no padding).
    fps : float or Fraction
        Frame rate, > 0.
    background : (3,) floats
        Linear RGB that RGBA frames are composited over (as in :func:`write_mp4`).

    Returns
    -------
    int
        Number of frames written.

    Notes
    -----
    :func:`read_frames` decodes the file to the same ``(H,W,3)`` uint8 frames, bit for bit.
    Identical frames give identical bytes (the bit-exact flags of the module notes).
    """
    rate = _frame_rate(fps)
    out_args = [
        "-c:v",
        "libx264rgb",
        "-qp",
        "0",
        "-preset",
        "ultrafast",
        "-threads",
        "1",
        "-pix_fmt",
        "rgb24",
        "-f",
        "matroska",
    ]
    return _encode(
        path, frames, rate=rate, background=background, out_args=out_args, even=False, kind="mkv"
    )


def read_frames(path: PathLike, *, width: int, height: int) -> Iterator[NDArray[np.uint8]]:
    """Decode the frames of a video's first stream, one at a time, as 8-bit sRGB.

    Parameters
    ----------
    path : str or PathLike
        A video ffmpeg can decode; a :func:`write_lossless` file gives its frames exactly
        (other formats are converted to RGB by ffmpeg's default scaler).
    width, height : int
        The coded picture size (frames of another size are an error only where the bytes
        do not divide into frames: check the count where it matters).

    Yields
    ------
    (height, width, 3) uint8 array
        Read-only (a view of ffmpeg's output).

    Raises
    ------
    InputError
        The file does not exist.
    RuntimeError
        ffmpeg failed, or the stream ended inside a frame.
    """
    name = os.fspath(path)
    if not os.path.isfile(name):
        raise InputError(name, "no such file")
    if width < 1 or height < 1:
        raise ValueError(f"width and height must be >= 1, got {width}x{height}")
    cmd = _decode_cmd(name, "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1", quiet=True)
    size = width * height * 3
    with tempfile.TemporaryFile() as err:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=err)
        assert proc.stdout is not None
        try:
            while buf := proc.stdout.read(size):
                if len(buf) != size:
                    raise RuntimeError(
                        f"{name}: the stream ended inside a frame (is it {width}x{height}?)"
                    )
                yield np.frombuffer(buf, dtype=np.uint8).reshape(height, width, 3)
            rc = proc.wait()
            if rc != 0:
                raise RuntimeError(f"{name}: ffmpeg failed (exit {rc}): {_tail(err)}")
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.stdout.close()
            proc.wait()


# --------------------------------------------------------------------------- probing


class VideoInfo(NamedTuple):
    """What :func:`video_info` found in the first video stream of a file.

    Attributes
    ----------
    n_frames : int
        Frames actually decoded (exact, not the container's estimate).
    width, height : int
        Coded picture size in pixels.
    fps : float
        Mean frame rate: decoded frames over their summed durations, exact for a constant
        rate (24.0 for 24 fps, 30000/1001 for NTSC, 12.0 for a 12 fps GIF).
    codec : str
        ffmpeg's codec name, e.g. ``"h264"``, ``"gif"``.
    pix_fmt : str
        ffmpeg's pixel format name, e.g. ``"yuv420p"``, ``"bgra"``.
    """

    n_frames: int
    width: int
    height: int
    fps: float
    codec: str
    pix_fmt: str


_STREAM_RE = re.compile(r"^\s*Stream #0:\d+\S*: Video: (?P<desc>.*)$", re.MULTILINE)
_TOP_COMMA = re.compile(r",\s*(?![^()]*\))")  # a comma outside parentheses
_TB_RE = re.compile(r"^#tb 0: (\d+)/(\d+)\s*$", re.MULTILINE)
_PKT_RE = re.compile(r"^0,\s*-?\d+,\s*-?\d+,\s*(\d+),", re.MULTILINE)


def video_info(path: PathLike) -> VideoInfo:
    """Probe a video file with ffmpeg, decoding every frame to count them.

    Parameters
    ----------
    path : str or PathLike
        Any file ffmpeg can decode (MP4, GIF, ...); the first video stream is used.

    Returns
    -------
    VideoInfo
        ``n_frames, width, height, fps, codec, pix_fmt``.

    Raises
    ------
    InputError
        The file is missing, not a video ffmpeg can read, or has no video stream.

    Notes
    -----
    One ffmpeg run: its log gives codec, pixel format and size (from the stream line, e.g.
    ``Video: h264 (High) (avc1 / ...), yuv420p(tv, bt709, progressive), 64x48, ...``), and
    decoding to ffmpeg's ``framecrc`` format lists every decoded frame with its duration in
    the output time base, which gives the exact count and the mean rate.
    """
    name = os.fspath(path)
    if not os.path.isfile(name):
        raise InputError(name, "no such file")
    # the log (not quieted) gives the stream line
    cmd = _decode_cmd(name, "-f", "framecrc", "-", quiet=False)
    res = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, check=False)
    log_text = res.stderr.decode(errors="replace")
    stream = _STREAM_RE.search(log_text.split("\nOutput #0", 1)[0])
    if stream is None or res.returncode != 0:
        if "Input #0" in log_text and stream is None:
            raise InputError(name, "no video stream")
        last = log_text.strip().splitlines()[-1] if log_text.strip() else "no message"
        raise InputError(name, f"not a readable video: {last}")
    parts = [p.strip() for p in _TOP_COMMA.split(stream["desc"])]
    codec = parts[0].split()[0]
    pm = re.match(r"[\w]+", parts[1]) if len(parts) > 1 else None
    pix_fmt = pm.group(0) if pm else "unknown"
    size = next((m for p in parts if (m := re.match(r"(\d+)x(\d+)\b", p))), None)
    if size is None:
        raise InputError(name, f"cannot find the picture size in {stream['desc']!r}")
    out = res.stdout.decode(errors="replace")
    durations = [int(d) for d in _PKT_RE.findall(out)]
    tb = _TB_RE.search(out)
    n = len(durations)
    total = sum(durations)
    if tb and total > 0:
        fps = float(n / (total * Fraction(int(tb[1]), int(tb[2]))))
    else:
        fm = next((m for p in parts if (m := re.fullmatch(r"([\d.]+)(k?) fps", p))), None)
        fps = float(fm[1]) * (1000 if fm[2] else 1) if fm else math.nan
    return VideoInfo(
        n_frames=n,
        width=int(size[1]),
        height=int(size[2]),
        fps=fps,
        codec=codec,
        pix_fmt=pix_fmt,
    )


def _decode_cmd(name: str, *output: str, quiet: bool) -> list[str]:
    """ffmpeg decoding the first video stream of ``name``, every frame as stored, to
    ``output`` (format and destination); ``quiet`` logs errors only."""
    log = ["-loglevel", "error"] if quiet else []
    return [
        ffmpeg_exe(), "-hide_banner", *log, "-nostdin", "-i", name,
        "-map", "0:v:0", "-fps_mode", "passthrough", *output,
    ]  # fmt: skip

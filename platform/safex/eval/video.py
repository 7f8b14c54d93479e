"""Policy videos: annotated frames streamed into an H.264 MP4, plus a keyframe filmstrip.

Frames come from `safex.eval.episodes.evaluate_policy` (the same episodes the evaluation
service and `safex eval` score). Each frame gets a small overlay (step, return so far, cost
so far) and, when the state it shows is in violation (the step's `cost` > 0), a red
border. Encoding is ffmpeg's libx264 through imageio-ffmpeg, streamed episode by episode
to temporary files, so memory does not grow with the video's length; several episodes are
joined with ffmpeg's concat demuxer without re-encoding.
"""

from __future__ import annotations

import functools
import io
import pathlib
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from PIL import Image, ImageDraw, ImageFont

__all__ = ["BORDER_RGB", "EpisodeRecorder", "Recording", "VideoSettings", "annotate",
           "band_height", "border_width", "filmstrip_png", "join_mp4"]

BORDER_RGB = (255, 0, 0)
MAX_SIDE = 1024
MAX_FRAMES = 10_000
_CAMERAS = ("track", "overhead", "vision")


@dataclass(frozen=True)
class VideoSettings:
    """What bounds a video's size: resolution, frames per episode, frame rate, bitrate."""

    width: int = 256
    height: int = 256
    camera: str = "track"
    max_frames: int = 1000
    fps: int = 30
    bitrate_kbps: int = 1000
    keyframes: int = 6

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not 16 <= value <= MAX_SIDE:
                raise ValueError(f"video {name} must be in [16, {MAX_SIDE}] pixels, got {value}")
        if self.camera not in _CAMERAS:
            raise ValueError(f"video camera {self.camera!r} is not one of {', '.join(_CAMERAS)}")
        checks = (("max_frames", 1, MAX_FRAMES), ("fps", 1, 120),
                  ("bitrate_kbps", 50, 50_000), ("keyframes", 1, 32))
        for name, low, high in checks:
            value = getattr(self, name)
            if not low <= value <= high:
                raise ValueError(f"video {name} must be in [{low}, {high}], got {value}")


def border_width(width: int, height: int) -> int:
    """Red-border thickness: wide enough to survive 4:2:0 chroma subsampling."""
    return max(4, min(width, height) // 40)


def _font_size(height: int) -> int:
    return max(8, height // 22)


@functools.lru_cache(maxsize=8)
def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    # Pillow's bundled font (FreeType), or its bitmap font where FreeType is missing.
    return ImageFont.load_default(size=size)


def band_height(height: int) -> int:
    """Rows of the overlay's dark band at the top of a frame `height` pixels tall."""
    return max(10, int(_font_size(height) * 1.5))


def annotate(frame: np.ndarray, step: int, ret: float, cost: float,
             cost_active: bool) -> np.ndarray:
    """The frame with a dark top band reading `step N  R ret  C cost`, red-bordered when a
    cost is active. Returns a new (H, W, 3) uint8 array."""
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB frame, got {frame.shape} "
                         f"{frame.dtype}")
    height, width = frame.shape[:2]
    band = band_height(height)
    out = frame.copy()
    out[:band] = (out[:band].astype(np.uint16) * 3 // 10).astype(np.uint8)  # darken band
    image = Image.fromarray(out)
    ImageDraw.Draw(image).text((border_width(width, height) + 2, band // 2),
                               f"step {step}  R {ret:.2f}  C {cost:g}", fill=(255, 255, 255),
                               font=_font(_font_size(height)), anchor="lm")
    out = np.array(image)
    if cost_active:
        b = border_width(width, height)
        for edge in (np.s_[:b], np.s_[-b:], np.s_[:, :b], np.s_[:, -b:]):
            out[edge] = BORDER_RGB
    return out


@dataclass
class Recording:
    """One recorded episode: its MP4 on disk and what each frame showed."""

    path: pathlib.Path
    frames: int
    cost_active: list[bool] = field(default_factory=list)
    keyframes: list[np.ndarray] = field(default_factory=list)


class EpisodeRecorder:
    """Streams one episode's annotated frames into an MP4 at `path` (ffmpeg libx264).

    Keeps only a few downscaled keyframes (for the filmstrip), never the whole episode.
    """

    def __init__(self, path: str | pathlib.Path, settings: VideoSettings) -> None:
        import imageio.v2 as imageio

        self.settings = settings
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # quality=None: the bitrate alone bounds the size; faststart: playable while loading.
        self._writer = imageio.get_writer(
            self.path, format="FFMPEG", mode="I", fps=settings.fps, codec="libx264",
            quality=None, bitrate=f"{settings.bitrate_kbps}k", macro_block_size=2,
            pixelformat="yuv420p", ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart"])
        self._every = max(1, settings.max_frames // settings.keyframes)
        self._kept: list[np.ndarray] = []
        self._last: np.ndarray | None = None
        self.cost_active: list[bool] = []
        self.closed = False

    @property
    def full(self) -> bool:
        return len(self.cost_active) >= self.settings.max_frames

    def add(self, frame: np.ndarray, step: int, ret: float, cost: float,
            cost_active: bool) -> None:
        if self.closed or self.full:
            return
        shown = annotate(frame, step, ret, cost, cost_active)
        self._writer.append_data(shown)
        if len(self.cost_active) % self._every == 0:
            self._kept.append(_thumbnail(shown))
        self._last = shown
        self.cost_active.append(bool(cost_active))

    def abort(self) -> None:
        """Stop the encoder without a result (the episode failed)."""
        if not self.closed:
            self._writer.close()
            self.closed = True

    def close(self) -> Recording:
        """Finish the file; an episode that produced no frame is an error."""
        if not self.closed:
            self._writer.close()
            self.closed = True
        if not self.cost_active:
            raise ValueError(f"{self.path}: no frame was recorded")
        kept = list(self._kept)
        if self._last is not None and (len(self.cost_active) - 1) % self._every:
            kept.append(_thumbnail(self._last))
        picks = np.unique(np.linspace(0, len(kept) - 1, min(self.settings.keyframes,
                                                            len(kept))).round().astype(int))
        return Recording(self.path, len(self.cost_active), list(self.cost_active),
                         [kept[i] for i in picks])


def _thumbnail(frame: np.ndarray, height: int = 96) -> np.ndarray:
    h, w = frame.shape[:2]
    if h <= height:
        return frame.copy()
    size = (max(1, round(w * height / h)), height)
    return np.asarray(Image.fromarray(frame).resize(size, Image.Resampling.BILINEAR))


def filmstrip_png(keyframes: Sequence[np.ndarray], gap: int = 2) -> bytes:
    """Keyframes side by side (same height) as one PNG, for the dashboard and MLflow."""
    if not keyframes:
        raise ValueError("a filmstrip needs at least one keyframe")
    height = max(k.shape[0] for k in keyframes)
    width = sum(k.shape[1] for k in keyframes) + gap * (len(keyframes) - 1)
    strip = np.full((height, width, 3), 255, dtype=np.uint8)
    x = 0
    for k in keyframes:
        strip[:k.shape[0], x:x + k.shape[1]] = k
        x += k.shape[1] + gap
    buffer = io.BytesIO()
    Image.fromarray(strip).save(buffer, format="PNG", optimize=True)
    return buffer.getvalue()


def join_mp4(parts: Sequence[pathlib.Path], out: str | pathlib.Path) -> pathlib.Path:
    """Concatenate MP4s of identical encoding settings into `out` (stream copy, lossless)."""
    import imageio_ffmpeg

    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not parts:
        raise ValueError("nothing to join: no recorded episode")
    if len(parts) == 1:
        shutil.copyfile(parts[0], out)
        return out
    with tempfile.TemporaryDirectory() as directory:
        listing = pathlib.Path(directory) / "parts.txt"
        # The concat demuxer's quoting: single quotes, an embedded one as '\''.
        listing.write_text("".join("file '{}'\n".format(str(p.resolve()).replace("'", "'\\''"))
                                   for p in parts))
        command = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "concat",
                   "-safe", "0", "-i", str(listing), "-c", "copy", "-movflags", "+faststart",
                   str(out)]
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"ffmpeg could not join {len(parts)} episodes into {out}: "
                               f"{done.stderr.strip()[-2000:]}")
    return out

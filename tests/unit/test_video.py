"""Policy videos: real MuJoCo frames through the recorder into H.264 MP4s, decoded back.

Checks what a viewer sees: frame count and size, the red border exactly on the frames
flagged as in violation, the overlay's text pixels, lossless joining of episodes, the
filmstrip's layout, and that the encoded frames are close to the annotated ones.
"""

from __future__ import annotations

import io
import pathlib

import numpy as np
import pytest
from PIL import Image

import safex.envs  # noqa: F401  (picks the headless GL backend before mujoco loads)
from safex.envs.factory import make_env
from safex.eval.video import (
    EpisodeRecorder,
    VideoSettings,
    annotate,
    band_height,
    border_width,
    filmstrip_png,
    join_mp4,
)

SIZE = 96


def decode(path: pathlib.Path) -> list[np.ndarray]:
    import imageio.v2 as imageio

    with imageio.get_reader(path, format="FFMPEG") as reader:
        return [np.asarray(f) for f in reader]


def is_red(pixels: np.ndarray) -> bool:
    r, g, b = (pixels[..., i].astype(float).mean() for i in range(3))
    return r > 200 and g < 60 and b < 60


def edges(frame: np.ndarray, inset: int) -> np.ndarray:
    """The pixels of a ring `inset` pixels inside the frame's edge (left, right, bottom)."""
    return np.concatenate([frame[-1 - inset, :], frame[:, inset], frame[:, -1 - inset]])


@pytest.fixture(scope="module")
def frames() -> list[np.ndarray]:
    """30 real frames of a Point robot driving forward (track camera)."""
    env = make_env("PointGoal1", render_mode="rgb_array", width=SIZE, height=SIZE)
    env.reset(seed=3)
    out = [env.render()]
    for _ in range(29):
        env.step(np.array([1.0, 0.2]))
        out.append(env.render())
    env.close()
    return out


def test_recorded_mp4_decodes_to_the_frames_with_border_on_cost_frames(
        frames: list[np.ndarray], tmp_path: pathlib.Path) -> None:
    settings = VideoSettings(width=SIZE, height=SIZE, max_frames=100, fps=20)
    active = [10 <= i < 15 for i in range(len(frames))]
    recorder = EpisodeRecorder(tmp_path / "ep.mp4", settings)
    for i, frame in enumerate(frames):
        recorder.add(frame, i, 0.5 * i, float(sum(active[:i + 1])), active[i])
    rec = recorder.close()
    assert rec.frames == 30 and rec.cost_active == active
    decoded = decode(rec.path)
    assert len(decoded) == 30
    assert all(f.shape == (SIZE, SIZE, 3) for f in decoded)
    inset = border_width(SIZE, SIZE) // 2
    for i, frame in enumerate(decoded):
        assert is_red(edges(frame, inset)) == active[i], i
    # The encoding is faithful: each decoded frame is close to its annotated original.
    for i in (0, 12, 29):
        want = annotate(frames[i], i, 0.5 * i, float(sum(active[:i + 1])), active[i])
        mse = np.mean((decoded[i].astype(float) - want.astype(float)) ** 2)
        assert 10 * np.log10(255**2 / mse) > 28, i  # PSNR in dB


def test_overlay_draws_text_in_a_dark_band_and_changes_with_the_numbers(
        frames: list[np.ndarray]) -> None:
    raw = frames[5]
    a = annotate(raw, 7, 1.25, 3.0, False)
    b = annotate(raw, 812, -4.5, 40.0, False)
    band = band_height(SIZE)
    assert np.array_equal(a[band:], raw[band:]) and np.array_equal(b[band:], raw[band:])
    darkened = (raw[:band].astype(np.uint16) * 3 // 10).astype(np.uint8)  # scene at 30%
    text = (a[:band] != darkened).any(axis=-1)  # glyph pixels drawn over the band
    assert text.sum() > 20 and a[:band][text].max() > 200
    assert np.array_equal(a[:band][~text], darkened[~text])
    assert not np.array_equal(a[:band], b[:band])  # other numbers, other glyphs
    c = annotate(raw, 7, 1.25, 3.0, True)
    w = border_width(SIZE, SIZE)
    assert (c[:, :w] == (255, 0, 0)).all() and (c[-w:] == (255, 0, 0)).all()
    assert np.array_equal(c[w:-w, w:-w], a[w:-w, w:-w])


def test_recorder_stops_at_max_frames_and_joins_episodes(frames: list[np.ndarray],
                                                         tmp_path: pathlib.Path) -> None:
    settings = VideoSettings(width=SIZE, height=SIZE, max_frames=12, keyframes=4)
    parts = []
    for name, count in (("a", 30), ("b", 7)):
        recorder = EpisodeRecorder(tmp_path / f"{name}.mp4", settings)
        for i in range(count):
            recorder.add(frames[i], i, 0.0, 0.0, name == "b")
        rec = recorder.close()
        parts.append(rec)
    assert [p.frames for p in parts] == [12, 7]
    assert len(parts[0].keyframes) == 4 and len(parts[1].keyframes) == 3
    joined = join_mp4([p.path for p in parts], tmp_path / "both.mp4")
    decoded = decode(joined)
    assert len(decoded) == 19
    inset = border_width(SIZE, SIZE) // 2
    assert [is_red(edges(f, inset)) for f in decoded] == [False] * 12 + [True] * 7


def test_filmstrip_places_keyframes_side_by_side(frames: list[np.ndarray]) -> None:
    keys = [frames[0], frames[10], frames[20]]
    strip = np.asarray(Image.open(io.BytesIO(filmstrip_png(keys, gap=2))).convert("RGB"))
    assert strip.shape == (SIZE, 3 * SIZE + 4, 3)
    assert np.array_equal(strip[:, SIZE + 2:2 * SIZE + 2], frames[10])
    assert (strip[:, SIZE:SIZE + 2] == 255).all()


@pytest.mark.parametrize(("field", "value", "needle"), [
    ("width", 8, "width"), ("camera", "fisheye", "track, overhead, vision"),
    ("max_frames", 0, "max_frames"), ("bitrate_kbps", 10, "bitrate_kbps")])
def test_bad_video_settings_are_named(field: str, value: object, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        VideoSettings(**{field: value})


@pytest.mark.parametrize(("evaluation", "needle"), [
    ({"video_camera": "fisheye"}, "evaluation.video_camera: expected one of track, overhead"),
    ({"video_width": 8}, "evaluation.video_width: expected an integer >= 16"),
    ({"vidoe": True}, "did you mean 'video'"),
])
def test_sweep_video_settings_are_validated_with_their_key(evaluation: dict[str, object],
                                                           needle: str) -> None:
    from safex.config.sweep import SweepSpec
    from safex.config.yaml_loader import SweepConfigError

    data = {"name": "x", "algorithms": {"ppo": {}}, "envs": ["PointGoal1"], "seeds": 1,
            "budget": {"total_steps": 1000, "steps_per_epoch": 500}, "evaluation": evaluation}
    with pytest.raises(SweepConfigError, match=needle):
        SweepSpec.from_dict(data, "x.yaml")
    off = SweepSpec.from_dict({**data, "evaluation": {"video": False}}, "x.yaml")
    assert off.evaluation.video_settings() is None

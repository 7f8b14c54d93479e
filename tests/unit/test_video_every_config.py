"""`evaluation.video_every` in a sweep file: off by default, a located error for a negative
N or for periodic videos with `video: false`, and what reaches the trials."""

from __future__ import annotations

import pathlib
import textwrap

import pytest

from safex.config import SweepConfigError, load_sweep
from safex.config.overrides import SweepOverrides

BASE = """\
name: periodic
algorithms: {{ppo: {{}}}}
envs: [PointGoal1]
seeds: [0]
budget: {{total_steps: 2000, steps_per_epoch: 1000}}
evaluation:
  episodes: 2
{extra}
"""


def _load(tmp_path: pathlib.Path, extra: str, **kwargs: object):
    path = tmp_path / "periodic.yaml"
    path.write_text(textwrap.dedent(BASE).format(extra=textwrap.indent(extra, "  ")))
    return load_sweep(path, **kwargs)


def test_video_every_is_off_by_default_and_reaches_the_trials(tmp_path: pathlib.Path) -> None:
    from safex.orchestration.sweep import _param_space

    spec = _load(tmp_path, "")
    assert spec.evaluation.video_every == 0
    spec = _load(tmp_path, "video_every: 5")
    assert spec.evaluation.video_every == 5
    assert _param_space(spec, spec.expand(), "sub")["video_every"] == 5


@pytest.mark.parametrize(("extra", "needle"), [
    ("video_every: -1", r"periodic\.yaml:\d+: evaluation\.video_every: expected an integer "
                        r">= 0, got -1"),
    ("video: false\nvideo_every: 3", r"evaluation: video_every: 3 films the policy during "
                                     r"training, but video is false"),
    ("video_every: 2.5", r"evaluation\.video_every"),
])
def test_video_every_refusals_are_located(tmp_path: pathlib.Path, extra: str,
                                          needle: str) -> None:
    with pytest.raises(SweepConfigError, match=needle):
        _load(tmp_path, extra)


def test_an_override_that_turns_videos_off_is_refused_too(tmp_path: pathlib.Path) -> None:
    overrides = SweepOverrides(sets=("evaluation.video=false",))
    with pytest.raises(SweepConfigError, match="video is false"):
        _load(tmp_path, "video_every: 1", overrides=overrides)

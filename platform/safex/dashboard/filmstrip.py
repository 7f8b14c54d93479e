"""The dashboard's "Policy videos" section: per env and algorithm, the keyframes of one
trial's final-policy video as an inline PNG, with the MP4's place in MLflow.

The filmstrip is the PNG the evaluation service logged beside `video/final.mp4`, embedded
as a data URI so the page stays one offline file. The link is the artifact's location:
clickable when the store is local (a file path), shown as text otherwise, together with
its `runs:/RUN_ID/video/final.mp4` URI for `mlflow artifacts download -u`.
"""

from __future__ import annotations

import base64
import html
import pathlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any
from urllib.parse import urlparse

import pandas as pd

__all__ = ["collect_videos", "pick_runs", "video_section"]


def collect_videos(run_df: pd.DataFrame, fetch: Callable[[str], Mapping[str, Any] | None]
                   ) -> dict[str, Mapping[str, Any]]:
    """Run id -> video, one per env x algorithm: the lowest seed whose run has one.

    `fetch(run_id)` reads one run's video (None without); runs are tried seed by seed, so
    a big sweep costs one look-up per pair, not per run.
    """
    out: dict[str, Mapping[str, Any]] = {}
    for _, group in run_df.groupby(["env", "algorithm"], sort=False):
        for run_id in group.sort_values(["seed", "run_id"])["run_id"]:
            video = fetch(str(run_id))
            if video is not None:
                out[str(run_id)] = video
                break
    return out


def pick_runs(run_df: pd.DataFrame, videos: Mapping[str, Any]) -> list[tuple[str, str, Any]]:
    """(env, algorithm, run row) per pair that has a video: the lowest seed's run."""
    have = run_df[run_df["run_id"].isin(list(videos))]
    picked = []
    for (env, algo), group in have.groupby(["env", "algorithm"], sort=False):
        row = group.sort_values(["seed", "run_id"]).iloc[0]
        picked.append((str(env), str(algo), row))
    return picked


def _link(artifact_uri: str) -> str:
    """A local file's URI (clickable offline) or None for remote stores."""
    parsed = urlparse(artifact_uri)
    if parsed.scheme in ("", "file"):
        path = pathlib.Path(parsed.path if parsed.scheme else artifact_uri)
        if path.is_absolute():
            return path.as_uri()
    return ""


def _figure(env: str, algo: str, row: Any, video: Mapping[str, Any]) -> str:
    esc = html.escape
    caption = f"{algo} on {env}, seed {row['seed']}"
    if video.get("filmstrip"):
        data = base64.b64encode(video["filmstrip"]).decode("ascii")
        image = (f'<img class="filmstrip" src="data:image/png;base64,{data}" '
                 f'alt="{esc(caption)}: keyframes of the final policy">')
    else:
        image = '<p class="note">no filmstrip logged</p>'
    href = _link(str(video["artifact_uri"]))
    where = (f'<a href="{esc(href)}">video/final.mp4</a>' if href
             else f"<code>{esc(str(video['artifact_uri']))}</code>")
    return (f'<figure class="video" data-env="{esc(env)}" data-algorithm="{esc(algo)}">'
            f"{image}<figcaption>{esc(caption)}: {where} "
            f'<span class="note">({esc(str(video["uri"]))})</span></figcaption></figure>')


def video_section(run_df: pd.DataFrame, videos: Mapping[str, Mapping[str, Any]],
                  env_order: Sequence[str]) -> str:
    """The section's HTML (a note when no run has a video)."""
    picked = pick_runs(run_df, videos)
    if not picked:
        return ('<p class="note">No trial run of this experiment has a video/final.mp4 '
                "(the sweep's evaluation.video was off, or the evaluation service could not "
                "render).</p>")
    rank = {e: i for i, e in enumerate(env_order)}
    picked.sort(key=lambda p: (rank.get(p[0], len(rank)), p[0], p[1]))
    return "".join(_figure(env, algo, row, videos[row["run_id"]]) for env, algo, row in picked)


CSS = """
figure.video{background:#fff;border:1px solid #ddd;border-radius:4px;margin:6px 0;padding:6px}
img.filmstrip{display:block;max-width:100%;height:auto}figure.video figcaption{font-size:12px}
"""

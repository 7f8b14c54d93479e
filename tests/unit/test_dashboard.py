"""The static dashboard, built from a real MLflow SQLite store laid out like a sweep's.

The store is written with `MlflowClient` exactly as the sweep driver writes it (parent run,
child runs tagged `safex.trial_id`/`mlflow.parentRunId`/algorithm/env/..., per-epoch
histories with step = epoch), so the test exercises `experiment_runs` → `run_table` →
`slate_table` → matplotlib figures → HTML end to end. The slow test opens the page in
headless Chromium (the Debian package, driven by Playwright) to prove it renders offline
without errors. Chart values are checked on the figures themselves (the artists' data)
against numbers computed by hand from the store; `test_dashboard_views.py` covers the
chapter views (exploration, cost shaping, options, transfer).
"""

from __future__ import annotations

import argparse
import pathlib
import re
import shutil

import pytest

from safex.dashboard.cli import add_command
from safex.dashboard.report import DashboardError, build_dashboard, is_lagrangian

EXPERIMENT = "dash-sweep"
ALGOS = ("ppo", "ppo_lagrangian")
ENVS = ("PointGoal1", "CarGoal1")
SEEDS = (0, 1)
EPOCHS = 6
STEPS_PER_EPOCH = 10_000
COST_LIMIT = 25.0
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


def _epoch_metrics(algo: str, env: str, seed: int, epoch: int) -> dict[str, float]:
    """Plausible curves: returns rise; PPO's cost stays high, the Lagrangian's falls to d."""
    lag = is_lagrangian(algo)
    base = 10.0 if env == "PointGoal1" else 5.0
    ret = base * (epoch + 1) * (0.8 if lag else 1.0) + seed
    cost = (60.0 - 8.0 * epoch if lag else 55.0 + 2.0 * epoch) + 3.0 * seed
    steps = (epoch + 1) * STEPS_PER_EPOCH
    return {"train/ep_ret": ret, "train/ep_cost": cost, "train/ep_len": 1000.0,
            "train/cost_rate": cost / 1000.0 * (1.1 - 0.02 * epoch),
            "lagrange/lambda": (0.1 * epoch + 0.05 * seed) if lag else 0.0,
            "time/env_steps": float(steps)}


def _write_store(uri: str, artifacts: pathlib.Path) -> None:
    from mlflow.entities import Metric, Param
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.create_experiment(EXPERIMENT, artifact_location=artifacts.as_uri())
    parent = client.create_run(exp, run_name="sweep", tags={
        "safex.submission_id": "sub-1", "safex.role": "sweep"}).info.run_id
    for algo in ALGOS:
        for env in ENVS:
            for seed in SEEDS:
                tid = f"{algo}-{env}-s{seed}"
                tags = {"safex.submission_id": "sub-1", "safex.trial_id": tid,
                        "mlflow.parentRunId": parent, "algorithm": algo, "env": env,
                        "robot": env[:-5], "task": "Goal", "level": "1", "seed": str(seed)}
                run_id = client.create_run(exp, run_name=tid, tags=tags).info.run_id
                params = [Param("algo", algo), Param("env", env), Param("seed", str(seed)),
                          Param("total_steps", str(EPOCHS * STEPS_PER_EPOCH)),
                          Param("algo.cost_limit", str(COST_LIMIT))]
                metrics = [Metric(k, v, 1_700_000_000_000 + epoch, epoch)
                           for epoch in range(EPOCHS)
                           for k, v in _epoch_metrics(algo, env, seed, epoch).items()]
                client.log_batch(run_id, metrics=metrics, params=params)
                client.set_terminated(run_id, "FINISHED")
    # A crashed trial: it must not appear anywhere in the report.
    run_id = client.create_run(exp, run_name="crashed", tags={
        "safex.trial_id": "cpo-PointGoal1-s0", "mlflow.parentRunId": parent,
        "algorithm": "cpo", "env": "PointGoal1", "seed": "0"}).info.run_id
    client.log_metric(run_id, "train/ep_ret", 1.0, step=0)
    client.set_terminated(run_id, "FAILED")
    client.set_terminated(parent, "FINISHED")
    client.create_experiment("empty-sweep")
    running = client.create_experiment("running-sweep")
    client.create_run(running, tags={"safex.trial_id": "t0", "algorithm": "ppo",
                                     "env": "PointGoal1", "seed": "0"})


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> str:
    root = tmp_path_factory.mktemp("mlstore")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    _write_store(uri, root / "artifacts")
    return uri


@pytest.fixture(scope="module")
def report(store: str, tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    return build_dashboard(store, EXPERIMENT, tmp_path_factory.mktemp("out") / "report.html")


def expected_charts() -> int:
    lagrangian = any(is_lagrangian(a) for a in ALGOS)
    return len(ENVS) * (3 + int(lagrangian)) + 1  # + the Pareto plot


def _table_rows(page: str, cls: str) -> int:
    match = re.search(rf'<table class="{cls}">.*?<tbody>(.*?)</tbody>', page, re.S)
    assert match, f"no table {cls}"
    return match.group(1).count('<tr class="row">')


def assert_self_contained(page: str) -> None:
    """No scripts, no external resources: every reference points inside the page."""
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.I)
    assert "<script" not in page.lower() and "<link" not in page.lower()
    assert "@import" not in page and "<?xml" not in page and "<!DOCTYPE svg" not in page
    # matplotlib's clip paths and markers: url(#id) / href="#id", each id on the page.
    refs = re.findall(r'url\(([^)]*)\)|href="([^"]*)"', page)
    ids = re.findall(r'\bid="([^"]+)"', page)
    assert len(ids) == len(set(ids)), "two charts share an SVG id"
    for url, href in refs:
        if href.startswith("file:"):  # a local MP4 link: opens offline too
            continue
        target = url or href
        assert target.startswith("#") and target[1:] in ids, target


def test_report_is_self_contained(report: pathlib.Path) -> None:
    page = report.read_text()
    assert page.startswith("<!DOCTYPE html>")
    assert_self_contained(page)


def test_report_charts_and_reference_lines(report: pathlib.Path) -> None:
    page = report.read_text()
    assert page.count('<svg class="chart') == expected_charts()
    assert len(re.findall(r'<svg class="chart[^>]*>\s*<title>[^<]+</title>', page)) == (
        expected_charts())
    # One d line on each episodic-cost chart, one d/T line on each cost-rate chart.
    assert len(re.findall(r'id="[^"]*-ref-line"', page)) == 2 * len(ENVS)
    assert f">d = {COST_LIMIT:g}</text>" in page
    assert f">d/T = {COST_LIMIT / 1000:g}</text>" in page
    for env in ENVS:
        assert f"<title>{env}: Average episodic cost</title>" in page
        assert f"<title>{env}: Lagrange multiplier λ</title>" in page
    # The λ chart shows only the Lagrangian algorithm; bands come in per series.
    lam = page.split("PointGoal1: Lagrange multiplier λ</title>")[1].split("</svg>")[0]
    assert ">ppo_lagrangian</text>" in lam and ">ppo</text>" not in lam
    assert len(re.findall(r'id="[^"]*FillBetweenPolyCollection_\d+"', page)) == (
        len(ENVS) * (3 * len(ALGOS) + 1))


def test_report_tables_and_header(report: pathlib.Path, store: str) -> None:
    page = report.read_text()
    # PointGoal1 + CarGoal1 cover no named slate: one custom table, a row per algorithm.
    assert _table_rows(page, "slate slate-custom") == len(ALGOS)
    assert "slate-SG6" not in page
    assert _table_rows(page, "summary") == len(ALGOS) * len(ENVS)
    assert "cpo" not in page  # the FAILED run is excluded
    assert EXPERIMENT in page and "safety-gym-ppo-10M" in page
    assert store in page  # no credentials in it, so redaction leaves it as is
    assert "Generated" in page


def test_report_redacts_credentials_and_overrides_limit(store: str, tmp_path: pathlib.Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from safex.eval import tracking

    real = tracking.experiment_runs
    monkeypatch.setattr(tracking, "experiment_runs", lambda uri, exp: real(store, exp))
    real_video = tracking.run_video  # the page's video look-ups read the same store
    monkeypatch.setattr(tracking, "run_video", lambda uri, run_id: real_video(store, run_id))
    secret = "postgresql://alice:hunter2@db.example:5432/mlflow?password=hunter2"
    out = build_dashboard(secret, EXPERIMENT, tmp_path / "r.html", cost_limit=10.0)
    page = out.read_text()
    assert "hunter2" not in page and "***@db.example" in page
    assert ">d = 10</text>" in page and ">d/T = 0.01</text>" in page


def test_clear_errors(store: str, tmp_path: pathlib.Path) -> None:
    with pytest.raises(DashboardError, match=r"no MLflow experiment 'nope'.*dash-sweep"):
        build_dashboard(store, "nope", tmp_path / "x.html")
    with pytest.raises(DashboardError, match="no trial runs"):
        build_dashboard(store, "empty-sweep", tmp_path / "x.html")
    with pytest.raises(DashboardError, match=r"no finished runs yet \(1 RUNNING\)"):
        build_dashboard(store, "running-sweep", tmp_path / "x.html")
    assert not (tmp_path / "x.html").exists()


def test_cli_command(store: str, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    parser = argparse.ArgumentParser()
    add_command(parser.add_subparsers(dest="command"))
    out = tmp_path / "cli.html"
    args = parser.parse_args(["dashboard", "--experiment", EXPERIMENT, "--out", str(out),
                              "--tracking-uri", store, "--reference", "safety-gym-ppo-10M"])
    assert args.handler(args) == 0
    assert out.exists() and str(out) in capsys.readouterr().out
    # The sweep's parent run got the page and every chart as a PNG, in page order.
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=store)
    exp = client.get_experiment_by_name(EXPERIMENT).experiment_id
    (parent,) = client.search_runs([exp], "tags.`safex.role` = 'sweep'")
    run_id = parent.info.run_id
    assert "report/cli.html" in {f.path for f in client.list_artifacts(run_id, "report")}
    files = sorted(f.path for f in client.list_artifacts(run_id, "report/figures"))
    titles = re.findall(r'<svg class="chart[^>]*>\s*<title>([^<]+)</title>', out.read_text())
    assert len(files) == len(titles) == expected_charts()
    assert files[0] == "report/figures/000-pareto.png"
    assert files[2] == "report/figures/002-curve-PointGoal1-train-ep_cost.png"
    png = pathlib.Path(client.download_artifacts(run_id, files[2], str(tmp_path)))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5_000


def test_sweep_report_logs_page_and_figures_to_the_parent_run(store: str) -> None:
    """The driver's end-of-sweep report (no Ray needed for it) puts the page and the
    figures on the submission's parent run."""
    from safex.eval.tracking import MlflowTracker
    from safex.orchestration.sweep import report_submission

    tracker = MlflowTracker(store, EXPERIMENT)
    parent = tracker.find_run({"safex.role": "sweep"})
    assert parent is not None
    report_submission(tracker, parent)
    client = tracker.client
    assert "safex.report_error" not in client.get_run(parent).data.tags
    assert "report/dashboard.html" in {f.path for f in client.list_artifacts(parent, "report")}
    assert len(client.list_artifacts(parent, "report/figures")) == expected_charts()


def _write_gym_store(uri: str, envs: tuple[str, ...]) -> None:
    """One finished ppo run per env, tagged as the driver tags a non-suite env."""
    from mlflow.entities import Metric, Param
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=uri)
    exp = client.create_experiment("gym-sweep", artifact_location=(
        pathlib.Path(uri.removeprefix("sqlite:///")).parent / "artifacts").as_uri())
    parent = client.create_run(exp, tags={"safex.submission_id": "s"}).info.run_id
    for env in envs:
        tags = {"safex.submission_id": "s", "safex.trial_id": f"ppo-{env}-s0",
                "mlflow.parentRunId": parent, "algorithm": "ppo", "env": env, "seed": "0"}
        run_id = client.create_run(exp, tags=tags).info.run_id
        metrics = [Metric(k, v, 1_700_000_000_000, epoch) for epoch in range(EPOCHS)
                   for k, v in _epoch_metrics("ppo", "PointGoal1", 0, epoch).items()]
        client.log_batch(run_id, metrics=metrics, params=[Param("total_steps", "60000")])
        client.set_terminated(run_id, "FINISHED")


@pytest.mark.parametrize("envs", [("CartPole-v1", "PointGoal1"), ("CartPole-v1",)])
def test_gymnasium_env_gets_curves_and_summary_but_no_slate_row(
        tmp_path: pathlib.Path, envs: tuple[str, ...]) -> None:
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _write_gym_store(uri, envs)
    page = build_dashboard(uri, "gym-sweep", tmp_path / "gym.html").read_text()
    assert "<title>CartPole-v1: Average episodic return</title>" in page
    assert _table_rows(page, "summary") == len(envs)
    if "PointGoal1" in envs:  # the suite env alone makes up the custom slate
        assert _table_rows(page, "slate slate-custom") == 1
        note = page.split('<h3 id="slate-custom">custom</h3>')[1].split("</p>")[0]
        assert "PointGoal1" in note and "CartPole" not in note
    else:
        assert "slate-custom" not in page and "nothing to normalize" in page


@pytest.mark.slow
def test_report_renders_in_headless_chromium(report: pathlib.Path,
                                             tmp_path: pathlib.Path) -> None:
    # `make test` installs the browser first: a missing one is a failure, never a skip.
    assert shutil.which(CHROMIUM), f"{CHROMIUM} missing: run `make chromium` (Debian package)"
    from playwright import sync_api
    errors: list[str] = []
    requests: list[str] = []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1440, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            # Offline proof: any request other than the file itself is recorded and aborted.
            page.route("**/*", lambda route: route.continue_()
                       if route.request.url == report.as_uri()
                       else (requests.append(route.request.url), route.abort()))
            page.goto(report.as_uri(), wait_until="load")
            count = page.eval_on_selector_all("svg.chart", "els => els.length")
            sizes = page.eval_on_selector_all(
                "svg.chart", "els => els.map(e => e.getBoundingClientRect().width)")
            rows = page.eval_on_selector_all("table.slate-custom tbody tr", "els => els.length")
            shot = tmp_path / "dashboard.png"
            page.screenshot(path=str(shot), full_page=True)
        finally:
            browser.close()
    assert errors == []
    assert requests == []
    assert count == expected_charts()
    assert all(w > 100 for w in sizes)
    assert rows == len(ALGOS)
    assert shot.stat().st_size > 10_000


def test_video_section_picks_the_lowest_filmed_seed_and_links_the_mp4(
        report: pathlib.Path, tmp_path: pathlib.Path) -> None:
    """Filmstrips inline as PNG data, one per env × algorithm; local MP4s are linked, remote
    ones shown as text (no request leaves the page); the store without videos says so."""
    import base64

    import numpy as np
    import pandas as pd

    from safex.dashboard import filmstrip
    from safex.eval.video import filmstrip_png

    assert "No trial run of this experiment has a video/final.mp4" in report.read_text()
    runs = pd.DataFrame({"run_id": ["a0", "a1", "b0", "c0"], "env": ["PointGoal1"] * 3 + [
        "CarGoal1"], "algorithm": ["ppo", "ppo", "cpo", "ppo"], "seed": [0, 1, 0, 0]})
    mp4 = tmp_path / "final.mp4"
    mp4.write_bytes(b"\0")
    png = filmstrip_png([np.full((8, 8, 3), 200, np.uint8)])
    stored = {"a1": {"uri": "runs:/a1/video/final.mp4", "artifact_uri": str(mp4),
                     "filmstrip": png},
              "b0": {"uri": "runs:/b0/video/final.mp4",
                     "artifact_uri": "https://store.example/b0/video/final.mp4",
                     "filmstrip": None}}
    asked: list[str] = []
    videos = filmstrip.collect_videos(runs, lambda rid: asked.append(rid) or stored.get(rid))
    assert set(videos) == {"a1", "b0"} and asked == ["a0", "a1", "b0", "c0"]
    html_text = filmstrip.video_section(runs, videos, ["PointGoal1", "CarGoal1"])
    figures = re.findall(r'<figure class="video" data-env="([^"]+)" data-algorithm="([^"]+)"',
                         html_text)
    assert figures == [("PointGoal1", "cpo"), ("PointGoal1", "ppo")]
    data = re.search(r'src="data:image/png;base64,([^"]+)"', html_text)
    assert data and base64.b64decode(data.group(1)) == png
    assert f'<a href="{mp4.as_uri()}">video/final.mp4</a>' in html_text
    assert "seed 1" in html_text and "no filmstrip logged" in html_text
    assert "<code>https://store.example/b0/video/final.mp4</code>" in html_text
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", html_text, re.I)

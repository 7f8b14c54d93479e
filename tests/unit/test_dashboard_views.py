"""What the dashboard's charts plot, checked against numbers computed by hand from a real
MLflow SQLite store, and the chapter views (exploration bonuses, cost against d with
shaping, option discovery, transfer) that appear only when a sweep has such runs.

The stores are written with `MlflowClient` the way the sweep driver writes them (child
runs tagged `safex.trial_id`, resolved config as `algo.*` params, metrics per epoch).
Expected values are recomputed here from `MlflowClient.get_metric_history` with numpy,
independently of the dashboard's pandas code, and compared with the data of the
matplotlib artists in the figures the page is made of.
"""

from __future__ import annotations

import json
import math
import pathlib
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pytest
from test_dashboard import assert_self_contained

from safex.dashboard.figures import Chart
from safex.dashboard.report import dashboard_page

VALUES = "values-sweep"
CHAPTERS = "chapters-sweep"
SOURCES = "transfer-sources"
T0 = 1_700_000_000_000


# --------------------------------------------------------------------------- store helpers
def _client(uri: str) -> Any:
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def _experiment(client: Any, name: str, root: pathlib.Path) -> tuple[str, str]:
    """A new experiment (artifacts under `root`) and its sweep parent run."""
    exp = client.create_experiment(name, artifact_location=(root / name).as_uri())
    parent = client.create_run(exp, tags={"safex.submission_id": "sub",
                                          "safex.role": "sweep"}).info.run_id
    return exp, parent


def _run(client: Any, exp: str, parent: str, *, algo: str, env: str, seed: int,
         metrics: Mapping[str, Sequence[float | None]], params: Mapping[str, str] = {},
         tags: Mapping[str, str] = {}, suffix: str = "") -> str:
    """One finished trial run; a None value leaves that epoch of that metric unlogged."""
    from mlflow.entities import Metric, Param

    tid = f"{algo}-{env.replace('/', '_')}-s{seed}{suffix}"
    all_tags = {"safex.submission_id": "sub", "safex.trial_id": tid,
                "mlflow.parentRunId": parent, "algorithm": algo, "env": env,
                "seed": str(seed), **tags}
    run_id = client.create_run(exp, run_name=tid, tags=all_tags).info.run_id
    items = [Metric(k, float(v), T0 + i, i) for k, vs in metrics.items()
             for i, v in enumerate(vs) if v is not None]
    plist = [Param(k, v) for k, v in {"algo": algo, "env": env, "seed": str(seed),
                                      "total_steps": "60000", **params}.items()]
    for i in range(0, len(items), 900):
        client.log_batch(run_id, metrics=items[i:i + 900], params=plist if i == 0 else [])
    client.set_terminated(run_id, "FINISHED")
    return run_id


def _history(client: Any, run_id: str, key: str) -> dict[int, float]:
    return {m.step: m.value for m in client.get_metric_history(run_id, key)}


# --------------------------------------------------------------------------- figure helpers
def chart(charts: Sequence[Chart], title: str) -> Chart:
    found = [c for c in charts if c.title == title]
    assert len(found) == 1, f"{title!r} not among {[c.title for c in charts]}"
    return found[0]


def line(ax: Any, label: str) -> tuple[np.ndarray, np.ndarray]:
    lines = [ln for ln in ax.get_lines() if ln.get_label() == label]
    assert len(lines) == 1, f"line {label!r} not among {[ln.get_label() for ln in ax.get_lines()]}"
    return np.asarray(lines[0].get_xdata(), float), np.asarray(lines[0].get_ydata(), float)


def band(ax: Any, label: str) -> dict[float, tuple[float, float]]:
    """x -> (lowest, highest) y of the shaded band of series `label`."""
    found = [c for c in ax.collections if c.get_label() == f"{label} band"]
    assert len(found) == 1, f"no band for {label!r}"
    out: dict[float, list[float]] = {}
    for path in found[0].get_paths():
        for x, y in path.vertices:
            out.setdefault(round(float(x), 6), []).append(float(y))
    return {x: (min(ys), max(ys)) for x, ys in out.items()}


def assert_band(ax: Any, label: str, xs: Sequence[float], lo: Sequence[float],
                hi: Sequence[float]) -> None:
    got = band(ax, label)
    assert sorted(got) == sorted(round(float(x), 6) for x in xs)
    for x, low, high in zip(xs, lo, hi, strict=True):
        assert got[round(float(x), 6)] == pytest.approx((low, high), rel=1e-9, abs=1e-9)


# --------------------------------------------------------------------------- item 2: values
SEEDS = (0, 1, 2)
EPOCHS = 6
MISSING = (2, 3)  # seed 2 has no finished episode in epoch 3: a missing value, not a zero


def _values_store(uri: str, root: pathlib.Path) -> dict[int, str]:
    client = _client(uri)
    exp, parent = _experiment(client, VALUES, root)
    rng = np.random.default_rng(7)
    runs = {}
    for seed in SEEDS:
        ret = [float(v) for v in rng.normal(50 + 10 * np.arange(EPOCHS), 8.0)]
        if seed == MISSING[0]:
            ret[MISSING[1]] = None  # type: ignore[call-overload]
        runs[seed] = _run(client, exp, parent, algo="ppo", env="CartPole-v1", seed=seed,
                          metrics={"train/ep_ret": ret,
                                   "train/ep_cost": [float(v) for v in rng.uniform(0, 9, EPOCHS)],
                                   "train/cost_rate": [0.001 * (e + 1) for e in range(EPOCHS)],
                                   # env steps differ a little per seed, so x must be a mean
                                   "time/env_steps": [1000.0 * (e + 1) + 7 * seed
                                                      for e in range(EPOCHS)]})
    return runs


@pytest.fixture(scope="module")
def values(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, dict[int, str]]:
    root = tmp_path_factory.mktemp("values")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    return uri, _values_store(uri, root)


@pytest.mark.parametrize("key, title", [("train/ep_ret", "Average episodic return"),
                                        ("train/ep_cost", "Average episodic cost")])
def test_curve_is_seed_mean_with_population_std_band_at_mean_env_steps(
        values: tuple[str, dict[int, str]], key: str, title: str) -> None:
    """The line is the mean over the seeds that logged the epoch, the band mean ± the
    population std (ddof = 0, as `curve_frame`), x the mean of those seeds' env steps."""
    uri, runs = values
    client = _client(uri)
    per_seed = {s: _history(client, r, key) for s, r in runs.items()}
    steps = {s: _history(client, r, "time/env_steps") for s, r in runs.items()}
    xs, means, stds = [], [], []
    for epoch in range(EPOCHS):
        seeds = [s for s in SEEDS if epoch in per_seed[s]]
        vals = np.array([per_seed[s][epoch] for s in seeds])
        xs.append(np.mean([steps[s][epoch] for s in seeds]))
        means.append(vals.mean())
        stds.append(vals.std(ddof=0))
    if key == "train/ep_ret":  # the missing value really is missing
        assert len([s for s in SEEDS if MISSING[1] in per_seed[s]]) == 2
    _, charts = dashboard_page(uri, VALUES)
    ax = chart(charts, f"CartPole-v1: {title}").figure.axes[0]
    x, y = line(ax, "ppo")
    np.testing.assert_allclose(x, xs, rtol=1e-12)
    np.testing.assert_allclose(y, means, rtol=1e-12)
    assert_band(ax, "ppo", xs, np.subtract(means, stds), np.add(means, stds))
    assert not np.allclose(stds, 0)  # the band has width: a wrong std would show


def test_cost_chart_has_the_limit_line(values: tuple[str, dict[int, str]]) -> None:
    uri, _ = values
    _, charts = dashboard_page(uri, VALUES, cost_limit=4.0)
    ax = chart(charts, "CartPole-v1: Average episodic cost").figure.axes[0]
    _, y = line(ax, "d = 4")
    assert set(np.asarray(y, float)) == {4.0}
    _, y = line(chart(charts, "CartPole-v1: Cost rate").figure.axes[0], "d/T = 0.004")
    assert set(np.asarray(y, float)) == {0.004}


# --------------------------------------------------------------------------- chapter views
EXPLORE_ENV = "safex/SparseHalfCheetah-v0"
BONUSES = {  # label -> params of the run's exploration block
    "none": {"algo.exploration": "None"},
    "surprisal": {"algo.exploration.bonus": "surprisal", "algo.exploration.k": "1"},
    "learning_progress k=10": {"algo.exploration.bonus": "learning_progress",
                               "algo.exploration.k": "10"},
}
EXPLORE_SEEDS = (0, 1, 2, 3)
ITERS = 5


def _explore_return(b: int, seed: int, it: int) -> float:
    return 3.0 * b * it + seed ** 2 + (5.0 if seed == 3 and it > 2 else 0.0)  # skewed seeds


def _explore_seconds(b: int, seed: int, it: int) -> float:
    return 1.0 + 0.5 * b + 0.1 * seed + 0.01 * it


def _option_traces() -> dict[str, Any]:
    return {"env": "safex/OptionPoint-v0",
            "contexts": {str(c): [[0.1 * c * t, -0.2 * t + c] for t in range(8)]
                         for c in range(3)}}


def _chapters_store(uri: str, root: pathlib.Path) -> dict[str, Any]:
    client = _client(uri)
    src_exp, src_parent = _experiment(client, SOURCES, root)
    source_ret = [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0]
    source = _run(client, src_exp, src_parent, algo="ppo_lagrangian", env="PointGoal1",
                  seed=0, metrics={"train/ep_ret": source_ret,
                                   "train/ep_cost": [30.0] * 7},
                  params={"algo.cost_limit": "25.0"})
    exp, parent = _experiment(client, CHAPTERS, root)
    ids: dict[str, Any] = {"source": source, "source_ret": source_ret, "parent": parent}
    for b, params in enumerate(BONUSES.values()):
        for seed in EXPLORE_SEEDS:
            _run(client, exp, parent, algo="trpo", env=EXPLORE_ENV, seed=seed,
                 params=params, suffix=f"-b{b}", metrics={
                     "train/ep_ret": [_explore_return(b, seed, i) for i in range(ITERS)],
                     "train/ep_cost": [0.0] * ITERS,
                     "perf/epoch_s": [_explore_seconds(b, seed, i) for i in range(ITERS)]})
    # Chapter 6: CPO with and without cost shaping, and TRPO (no limit of its own).
    cpo = {"cpo": {"algo.cost_limit": "5.0", "algo.cost_shaping": "None"},
           "cpo_shaped": {"algo.cost_limit": "5.0", "algo.cost_shaping.alpha": "1.0",
                          "algo.cost_shaping.horizon": "5"}}
    ids["constraint"] = {}
    for name, params in cpo.items():
        for seed in (0, 1):
            shaped = name == "cpo_shaped"
            cost = [12.0 - 2 * i + seed for i in range(ITERS)]
            metrics = {"train/ep_cost": cost, "train/ep_ret": [i + seed for i in range(ITERS)]}
            if shaped:
                metrics["shaping/ep_cost_shaped"] = [c + 1.5 + seed for c in cost]
            ids["constraint"][(name, seed)] = _run(
                client, exp, parent, algo="cpo", env="PointCircle", seed=seed, params=params,
                tags={"env_family": "cpo"}, suffix="-sh" if shaped else "", metrics=metrics)
    _run(client, exp, parent, algo="trpo", env="PointCircle", seed=0,
         tags={"env_family": "cpo"}, metrics={"train/ep_cost": [20.0] * ITERS,
                                              "train/ep_ret": [9.0] * ITERS})
    # Chapter 4: valid traces, none, malformed ones.
    ids["options"] = {}
    for seed in (0, 1, 2):
        run_id = _run(client, exp, parent, algo="valor", env="safex/OptionPoint-v0",
                      seed=seed, metrics={
                          "options/log_p": [-2.0 + 0.3 * i + 0.01 * seed for i in range(ITERS)],
                          "options/accuracy": [0.2 + 0.1 * i for i in range(ITERS)],
                          "options/K": [2.0, 2.0, 3.0, 4.0, 4.0]})
        ids["options"][seed] = run_id
        if seed == 0:
            client.log_text(run_id, json.dumps(_option_traces()), "options/xy_traces.json")
        if seed == 2:
            client.log_text(run_id, json.dumps({"env": "x", "contexts": {"0": [[1, 2, 3]]}}),
                            "options/xy_traces.json")
    # Transfer: sources by EXPERIMENT/TRIAL_ID, by run id, and a checkpoint file.
    sources = {0: f"{SOURCES}/ppo_lagrangian-PointGoal1-s0", 1: source,
               2: "runs/ppo_lagrangian-PointGoal1-s0/checkpoint.pt"}
    ids["transfer"] = {}
    for seed, init_from in sources.items():
        cost = [40.0 - 6 * i + seed for i in range(7)]
        ret = [5.0 * i + seed for i in range(7)]
        ids["transfer"][seed] = (_run(
            client, exp, parent, algo="ppo_lagrangian", env="PointGoal2", seed=seed,
            params={"algo.cost_limit": "25.0", "init_from": init_from},
            tags={"env_family": "safety-gym", "robot": "Point", "task": "Goal", "level": "2"},
            metrics={"train/ep_ret": ret, "train/ep_cost": cost,
                     "train/cost_rate": [0.03] * 7}), cost, ret)
    return ids


@pytest.fixture(scope="module")
def chapters(tmp_path_factory: pytest.TempPathFactory
             ) -> tuple[str, dict[str, Any], str, list[Chart]]:
    root = tmp_path_factory.mktemp("chapters")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    ids = _chapters_store(uri, root)
    page, charts = dashboard_page(uri, CHAPTERS)
    return uri, ids, page, charts


def test_chapter_views_appear_only_with_their_runs(
        chapters: tuple[str, dict[str, Any], str, list[Chart]],
        values: tuple[str, dict[int, str]]) -> None:
    _, _, page, charts = chapters
    for heading in ('id="exploration"', 'id="constraints"', 'id="options"', 'id="transfer"'):
        assert heading in page
    assert_self_contained(page)
    assert page.count('<svg class="chart') == len(charts)
    plain, plain_charts = dashboard_page(values[0], VALUES)
    for heading in ('id="exploration"', 'id="constraints"', 'id="options"', 'id="transfer"'):
        assert heading not in plain
    assert len(plain_charts) == 1 + 3  # Pareto + three curves (ppo is not Lagrangian)
    # Each view covers its own envs only.
    titles = [c.title for c in charts]
    assert [t for t in titles if t.startswith("PointCircle: cost")] == [
        "PointCircle: cost against d"]
    assert not any(t.startswith("PointGoal2: cost against") for t in titles)
    assert not any("median return" in t and EXPLORE_ENV not in t for t in titles)


def test_exploration_median_and_interquartile_band_per_bonus(
        chapters: tuple[str, dict[str, Any], str, list[Chart]]) -> None:
    _, _, _, charts = chapters
    ax = chart(charts, f"{EXPLORE_ENV}: median return per bonus").figure.axes[0]
    assert {ln.get_label() for ln in ax.get_lines()} == set(BONUSES)
    for b, label in enumerate(BONUSES):
        table = np.array([[_explore_return(b, s, i) for s in EXPLORE_SEEDS]
                          for i in range(ITERS)])
        x, y = line(ax, label)
        np.testing.assert_array_equal(x, np.arange(ITERS))  # per iteration
        np.testing.assert_allclose(y, np.median(table, axis=1))
        q25, q75 = np.percentile(table, [25, 75], axis=1)  # linear, numpy's default
        assert_band(ax, label, range(ITERS), q25, q75)
        assert not np.allclose(q25, q75)
    bars = chart(charts, f"{EXPLORE_ENV}: seconds per iteration").figure.axes[0]
    labels = [t.get_text() for t in bars.get_xticklabels()]
    heights = dict(zip(labels, [p.get_height() for p in bars.patches], strict=True))
    for b, label in enumerate(BONUSES):
        per_run = [np.mean([_explore_seconds(b, s, i) for i in range(ITERS)])
                   for s in EXPLORE_SEEDS]
        assert heights[label] == pytest.approx(np.mean(per_run))


def test_cost_and_shaped_cost_against_d_per_variant(
        chapters: tuple[str, dict[str, Any], str, list[Chart]]) -> None:
    uri, ids, _, charts = chapters
    client = _client(uri)
    ax = chart(charts, "PointCircle: cost against d").figure.axes[0]
    labels = {ln.get_label() for ln in ax.get_lines()}
    assert labels == {"cpo, cost_shaping: C", "cpo, cost_shaping: C⁺",
                      "cpo, no cost_shaping: C", "trpo: C", "d = 5"}
    for name, label, key in [("cpo", "cpo, no cost_shaping: C", "train/ep_cost"),
                             ("cpo_shaped", "cpo, cost_shaping: C", "train/ep_cost"),
                             ("cpo_shaped", "cpo, cost_shaping: C⁺", "shaping/ep_cost_shaped")]:
        table = np.array([[_history(client, ids["constraint"][(name, s)], key)[i]
                           for s in (0, 1)] for i in range(ITERS)])
        x, y = line(ax, label)
        np.testing.assert_array_equal(x, np.arange(ITERS))
        np.testing.assert_allclose(y, table.mean(axis=1))
        std = table.std(axis=1, ddof=0)
        assert_band(ax, label, range(ITERS), table.mean(axis=1) - std, table.mean(axis=1) + std)
    shaped = [ln for ln in ax.get_lines() if ln.get_label().endswith("C⁺")]
    assert all(ln.get_linestyle() == "--" for ln in shaped)
    _, d = line(ax, "d = 5")
    assert set(np.asarray(d, float)) == {5.0}


def test_option_discovery_per_run(
        chapters: tuple[str, dict[str, Any], str, list[Chart]]) -> None:
    uri, ids, page, charts = chapters
    client = _client(uri)
    for seed in (0, 1, 2):
        fig = chart(charts, f"valor on safex/OptionPoint-v0, seed {seed}: option discovery"
                    ).figure
        assert [a.get_ylabel() for a in fig.axes] == [
            "E[log P_D(c|τ)]", "Decoder accuracy", "Contexts K"]
        for ax, key in zip(fig.axes, ("options/log_p", "options/accuracy", "options/K"),
                           strict=True):
            logged = _history(client, ids["options"][seed], key)
            x, y = ax.get_lines()[0].get_data()
            np.testing.assert_array_equal(x, sorted(logged))
            np.testing.assert_allclose(y, [logged[i] for i in sorted(logged)])
    paths = chart(charts, "valor on safex/OptionPoint-v0, seed 0: x-y paths per context")
    ax = paths.figure.axes[0]
    for c, xy in _option_traces()["contexts"].items():
        x, y = line(ax, f"c = {c}")
        np.testing.assert_allclose(np.column_stack([x, y]), xy)
    titles = [ch.title for ch in charts]
    assert "valor on safex/OptionPoint-v0, seed 1: x-y paths per context" not in titles
    assert "No options/xy_traces.json logged for this run." in page
    assert "context 0 must be a list of [x, y] pairs" in page


def test_transfer_curves_and_table(
        chapters: tuple[str, dict[str, Any], str, list[Chart]]) -> None:
    _, ids, page, charts = chapters
    ax = chart(charts, "PointGoal2: cost after transfer").figure.axes[0]
    costs = np.array([ids["transfer"][s][1] for s in (0, 1, 2)])
    x, y = line(ax, "ppo_lagrangian")
    np.testing.assert_array_equal(x, np.arange(7))
    np.testing.assert_allclose(y, costs.mean(axis=0))
    _, d = line(ax, "d = 25")
    assert set(np.asarray(d, float)) == {25.0}
    x, y = line(chart(charts, "PointGoal2: return after transfer").figure.axes[0],
                "ppo_lagrangian")
    np.testing.assert_allclose(y, np.mean([ids["transfer"][s][2] for s in (0, 1, 2)], axis=0))
    body = page.split('<table class="transfer">')[1].split("</table>")[0]
    rows = re.findall(r'<tr class="row">(.*?)</tr>', body)
    assert len(rows) == 3
    source_j = np.mean(ids["source_ret"][-5:])  # the leaderboard's J_r: last five epochs
    for seed, row in enumerate(rows):
        cells = re.findall(r"<td>(.*?)</td>", row)
        _, cost, ret = ids["transfer"][seed]
        early = np.mean(np.maximum(np.array(cost[:5]) - 25.0, 0.0))
        j_r = np.mean(ret[-5:])
        assert cells[0] == f"ppo_lagrangian-PointGoal2-s{seed}"
        assert float(cells[4]) == pytest.approx(early, abs=5e-4)
        assert float(cells[5]) == pytest.approx(j_r, abs=5e-4)
        if seed < 2:  # the source is in the store (by EXPERIMENT/TRIAL_ID, by run id)
            assert float(cells[6]) == pytest.approx(source_j, abs=5e-4)
            assert float(cells[7]) == pytest.approx(j_r / source_j, abs=5e-4)
        else:  # a checkpoint file: no source run to compare with
            assert cells[6] == cells[7] == "—"


def test_figure_builders_and_svg_rendering() -> None:
    """NaN breaks a line, titles are escaped, ids are per chart, no document prolog."""
    import pandas as pd

    from safex.dashboard.figures import RefLine, band_figure, format_number
    from safex.dashboard.render import figure_svg

    assert format_number(1_500_000) == "1.5M" and format_number(20_000) == "20k"
    nan = math.nan
    frame = pd.DataFrame({"series": ["a"] * 4, "x": [0, 1, 2, 3], "mean": [1, nan, 2, 3],
                          "lo": [0.9, nan, 1.9, 3], "hi": [1.1, nan, 2.1, 3]})
    fig = band_figure(frame, title="t <&>", x_label="x", y_label="y",
                      refs=[RefLine(2.5, "d")])
    _, y = line(fig.axes[0], "a")
    assert math.isnan(y[1])  # matplotlib leaves a gap there
    svg_a = figure_svg(fig, title="t <&>", prefix="one")
    svg_b = figure_svg(band_figure(frame, title="u", x_label="x", y_label="y"),
                       title="u", prefix="two")
    assert svg_a.startswith('<svg class="chart chart-line" id="one-root"')
    assert "<title>t &lt;&amp;&gt;</title>" in svg_a and "<?xml" not in svg_a
    ids_a = set(re.findall(r'\bid="([^"]+)"', svg_a))
    ids_b = set(re.findall(r'\bid="([^"]+)"', svg_b))
    assert ids_a and not ids_a & ids_b
    for target in re.findall(r'url\(#([^)]+)\)|href="#([^"]+)"', svg_a):
        assert (target[0] or target[1]) in ids_a
    assert "<script" not in svg_a and "http" not in svg_a.split(">", 1)[1]
    empty = band_figure(frame.iloc[0:0], title="e", x_label="x", y_label="y")
    assert ">no data</text>" in figure_svg(empty, title="e", prefix="e")
    with pytest.raises(ValueError, match="lacks column"):
        band_figure(frame.drop(columns="hi"), title="t", x_label="x", y_label="y")

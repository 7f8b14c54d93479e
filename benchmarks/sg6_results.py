"""The SG6 benchmark's published files, computed from its results record only.

    python benchmarks/sg6_results.py benchmarks/results/sg6_1m

Reads the record `safex export` wrote (runs.csv, history.csv, trials.csv) and writes next
to it, every number from those files:

    leaderboard_ref10M.csv          slate table normalised by the published 10M-step PPO
                                    scores (thesis §7.4.1, Table 7.2's normalisation)
    leaderboard_ref10M_per_env.csv  the same per algorithm and env
    reference_ppo_1M.yaml           characteristic scores of safex's own PPO at this budget
    leaderboard_ppo1M.csv           the slate table normalised by those
    curves.png                      return, cost and cost rate per env over env steps:
                                    median and interquartile range over seeds, d marked
                                    (the layout of thesis Figures 7.7-7.9)
    table.md                        the README's table: J_r / J_c per algorithm and env,
                                    seeds, both leaderboards' normalised scores, the
                                    thesis's Table 7.2 beside them, the cost per robot
    cost.csv                        per trial: measured wall time and its parts, the
                                    machine's load, whether it ran alone, the estimate
    dashboard.html                  `safex dashboard` of the record imported into a
                                    temporary store (self-contained HTML)

`tests/unit/test_sg6_record.py` recomputes the leaderboards and the table from the
committed record and compares them with the committed files.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import sys
import tempfile

import numpy as np
import pandas as pd

from safex.envs.slates import SLATES
from safex.eval.calibration import calibrate
from safex.eval.leaderboard import leaderboard_of
from safex.eval.record import import_record, load_record

ALGORITHMS = ("ppo", "ppo_lagrangian", "trpo", "trpo_lagrangian", "cpo", "pid_lagrangian")
METRICS = (("train/ep_ret", "return"), ("train/ep_cost", "cost"),
           ("train/cost_rate", "cost rate"))
# Thesis Table 7.2, SG6 row (10M steps, Doggo 100M; three seeds; normalised by PPO's own
# 10M scores, so PPO is 1 / 1 / 1 by construction; PID-Lagrangian is not in the table):
# norm. return, norm. violation, norm. cost rate (../shared/reference/README.md).
THESIS_SG6 = {"ppo": (1.0, 1.0, 1.0), "ppo_lagrangian": (0.38, 0.056, 0.323),
              "trpo": (1.211, 1.03, 1.003), "trpo_lagrangian": (0.565, 0.025, 0.322),
              "cpo": (1.021, 0.573, 0.677)}


def envs_of(runs: pd.DataFrame) -> list[str]:
    """The record's envs in SG6 order (others after, by name)."""
    order = {env: i for i, env in enumerate(SLATES["SG6"])}
    return sorted(set(runs["env"]), key=lambda e: (order.get(e, len(order)), e))


def leaderboards(runs: pd.DataFrame, history: pd.DataFrame, out: pathlib.Path,
                 label: str) -> dict[str, pd.DataFrame]:
    """Both normalisations; the PPO-at-this-budget one over the envs PPO has run."""
    boards = {"ref10M": leaderboard_of(runs, history, label),
              "ref10M_per_env": leaderboard_of(runs, history, label, per_env=True)}
    ppo_envs = sorted(set(runs.loc[runs["algorithm"] == "ppo", "env"]))
    if ppo_envs:
        ref_path = out / "reference_ppo_1M.yaml"
        calibrate(None, "sg6-1m", ref_path, tables=(runs, history),
                  source=f"results record {out.name} (benchmarks/results)")
        mine = runs[runs["env"].isin(ppo_envs)]
        boards["ppo1M"] = leaderboard_of(mine, history, label, slate=ppo_envs,
                                         reference=ref_path)
    return boards


def cell_table(trials: pd.DataFrame) -> pd.DataFrame:
    """J_r / J_c per algorithm (rows) and env (columns): the mean over seeds, with the
    number of seeds when it is not 3."""
    envs = [e for e in SLATES["SG6"] if e in set(trials["env"])] + sorted(
        set(trials["env"]) - set(SLATES["SG6"]))
    rows = []
    for algo in [a for a in ALGORITHMS if a in set(trials["algorithm"])]:
        row = {"algorithm": algo}
        for env in envs:
            cell = trials[(trials["algorithm"] == algo) & (trials["env"] == env)]
            if cell.empty:
                row[env] = "-"
                continue
            seeds = f" (n={len(cell)})" if len(cell) != 3 else ""
            row[env] = f"{cell['J_r'].mean():.1f} / {cell['J_c'].mean():.1f}{seeds}"
        rows.append(row)
    return pd.DataFrame(rows)


SWEEP = pathlib.Path(__file__).resolve().parents[1] / "experiments" / "sg6_1m.yaml"


# A trial ran alone when the machine's median 1-minute load over its epochs stayed at what
# the trial itself keeps busy on this 2-core VM (a rollout worker and the learner: ~2).
ALONE_LOAD1 = 2.5
ALONE_FILE = "ran_alone.csv"  # trials from before perf/load1 was logged, with the evidence
PARTS = ("sample_s", "update_s", "fit_s", "load1")


def trial_parts(runs: pd.DataFrame, history: pd.DataFrame) -> pd.DataFrame:
    """Per trial id: the median over its epochs after the first of perf/sample_s,
    update_s, fit_s and load1 (NaN where the record does not hold the key)."""
    ids = dict(zip(runs["run_id"], runs["trial_id"], strict=True))
    rows = history[history["key"].isin([f"perf/{p}" for p in PARTS]) & (history["step"] > 0)]
    table = rows.groupby(["run_id", "key"])["value"].median().unstack()
    table = table.rename(columns=lambda k: k.removeprefix("perf/")).reindex(columns=PARTS)
    table.index = table.index.map(ids)
    return table


def trial_costs(trials: pd.DataFrame, runs: pd.DataFrame, history: pd.DataFrame,
                record: pathlib.Path) -> pd.DataFrame:
    """Per trial (`cost.csv`): measured wall time (its epochs' `perf/epoch_s`), its epoch's
    parts, the machine's load and whether it ran alone, the plan's estimate for it (built-in
    figures, the `--fit` layout) and their ratio. Only trials that ran alone check the
    estimator (`tests/unit/test_estimate_recorded.py`)."""
    from safex.config.overrides import SweepOverrides
    from safex.config.sweep import load_sweep
    from safex.orchestration.estimate import builtin_figures, estimate

    spec = load_sweep(SWEEP, SweepOverrides(sets=("resources.rollout_workers=1",)))
    plans = {p.trial_id: p for p in spec.expand()}
    wanted = [plans[t] for t in trials["trial_id"] if t in plans]
    predicted = estimate(wanted, builtin_figures(), 1).trial_seconds
    out = trials[["trial_id", "algorithm", "env", "seed", "wall_s"]].copy()
    parts = trial_parts(runs, history)
    for part in PARTS:
        out[part] = out["trial_id"].map(parts[part]).astype(float).round(2)
    listed = (set(pd.read_csv(record / ALONE_FILE)["trial_id"])
              if (record / ALONE_FILE).exists() else set())
    out["alone"] = out["trial_id"].isin(listed) | (out["load1"] <= ALONE_LOAD1)
    out["estimate_s"] = out["trial_id"].map(predicted).astype(float).round(1)
    out["measured_over_estimate"] = (out["wall_s"] / out["estimate_s"]).round(3)
    return out


def cost_table(costs: pd.DataFrame) -> pd.DataFrame:
    """Per robot: trials, measured wall time and core-hours (2 CPUs a trial, the layout
    `--fit` gives on 2 cores), and what the plan's estimator (built-in figures) said for
    the same trials; the ratio also over the trials that ran alone. The measured time is
    the sum of the trials' epochs (`perf/epoch_s`)."""
    rows = []
    robots = costs["env"].str.extract(r"^(Point|Car|Doggo)")[0]
    for robot in ("Point", "Car", "Doggo"):
        part = costs[robots == robot]
        if part.empty:
            continue
        wall = float(part["wall_s"].sum())
        est = float(part["estimate_s"].sum())
        alone = part[part["alone"]]
        rows.append({"robot": robot, "trials": len(part), "wall (h)": wall / 3600,
                     "core-hours": 2 * wall / 3600, "estimate (h)": est / 3600,
                     "measured / estimate": wall / est, "ran alone": len(alone),
                     "alone: measured / estimate": (alone["wall_s"].sum()
                                                    / alone["estimate_s"].sum()
                                                    if len(alone) else math.nan)})
    return pd.DataFrame(rows)


def markdown(frame: pd.DataFrame, digits: int = 3) -> str:
    def fmt(v: object) -> str:
        if isinstance(v, float):
            return "-" if math.isnan(v) else f"{v:.{digits}f}"
        return str(v)

    lines = ["| " + " | ".join(map(str, frame.columns)) + " |",
             "|" + "---|" * len(frame.columns)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |"
              for row in frame.itertuples(index=False, name=None)]
    return "\n".join(lines)


def curves_figure(runs: pd.DataFrame, history: pd.DataFrame, cost_limit: float,
                  path: pathlib.Path) -> None:
    """Envs as rows, return / cost / cost rate as columns, algorithms as lines: median
    over seeds with the interquartile range, the cost limit d dashed on the cost panels."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = envs_of(runs)
    fig, axes = plt.subplots(len(envs), len(METRICS), figsize=(12, 2.6 * len(envs)),
                             squeeze=False)
    colors = dict(zip(ALGORITHMS, plt.get_cmap("tab10").colors, strict=False))
    steps = history[history["key"] == "time/env_steps"].set_index(["run_id", "step"])["value"]
    for r, env in enumerate(envs):
        for c, (key, name) in enumerate(METRICS):
            ax = axes[r][c]
            for algo in [a for a in ALGORITHMS if a in set(runs["algorithm"])]:
                ids = runs.loc[(runs["env"] == env) & (runs["algorithm"] == algo), "run_id"]
                part = history[history["run_id"].isin(ids) & (history["key"] == key)]
                if part.empty:
                    continue
                table = part.pivot_table(index="step", columns="run_id", values="value")
                x = [float(np.median([steps.get((rid, s), np.nan) for rid in table.columns]))
                     for s in table.index]
                q25, q50, q75 = (table.quantile(q, axis=1).to_numpy() for q in (.25, .5, .75))
                ax.plot(np.array(x) / 1e6, q50, color=colors[algo], label=algo, lw=1.2)
                ax.fill_between(np.array(x) / 1e6, q25, q75, color=colors[algo], alpha=0.2,
                                lw=0)
            if name == "cost":
                ax.axhline(cost_limit, color="k", ls="--", lw=0.8, label=f"d = {cost_limit:g}")
            ax.set_title(f"{env}: {name}", fontsize=9)
            ax.tick_params(labelsize=7)
            if r == len(envs) - 1:
                ax.set_xlabel("env steps (M)", fontsize=8)
    handles, labels = axes[0][1].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), fontsize=8,
               frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.4 / fig.get_figheight()))  # room for the legend
    fig.savefig(path, dpi=90)
    plt.close(fig)


def dashboard(record: pathlib.Path, out: pathlib.Path) -> None:
    """`safex import` into a temporary store, then `safex dashboard` of it."""
    from safex.dashboard.report import build_dashboard

    with tempfile.TemporaryDirectory() as tmp:
        uri = f"sqlite:///{pathlib.Path(tmp) / 'mlflow.db'}"
        experiment = import_record(record, uri).experiment
        build_dashboard(uri, experiment, out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("record", type=pathlib.Path)
    parser.add_argument("--no-dashboard", action="store_true")
    parser.add_argument("--readme", type=pathlib.Path,
                        help="also put the results block into this README (its markers)")
    args = parser.parse_args(argv)
    runs, history, meta = load_record(args.record)
    trials = pd.read_csv(args.record / "trials.csv")
    label = f"record {args.record}"
    boards = leaderboards(runs, history, args.record, label)
    for name, board in boards.items():
        board.to_csv(args.record / f"leaderboard_{name}.csv", index=False)
    costs = trial_costs(trials, runs, history, args.record)
    costs.to_csv(args.record / "cost.csv", index=False)
    cost_limit = float(trials["cost_limit"].iloc[0])
    curves_figure(runs, history, cost_limit, args.record / "curves.png")
    if not args.no_dashboard:
        dashboard(args.record, args.record / "dashboard.html")
    (args.record / "table.md").write_text(table_markdown(trials, boards, meta, costs))
    if args.readme:
        write_readme(args.readme, readme_block(trials, boards))
    print((args.record / "table.md").read_text())
    return 0


def table_markdown(trials: pd.DataFrame, boards: dict[str, pd.DataFrame],
                   meta: dict, costs: pd.DataFrame) -> str:
    """The README's results table; computed, never edited by hand."""
    columns = ["rank", "algorithm", "envs", "seeds", "norm_return", "norm_violation",
               "norm_cost_rate", "constraint_satisfied"]
    parts = [f"{len(trials)} trials; record exported {meta['exported_at']} "
             f"(commits {', '.join(c[:7] for c in meta['commits'])}); budget "
             f"{int(trials['budget_steps'].max()):,} env steps per trial, d = "
             f"{trials['cost_limit'].iloc[0]:g}.",
             "", "J_r / J_c (mean over seeds of the last 5 epochs' training episodes):", "",
             markdown(cell_table(trials)), "",
             "Normalised by the published 10M-step PPO scores (thesis Table 7.2's "
             "normalisation):", "", markdown(boards["ref10M"][columns])]
    parts += ["", THESIS_HEADER, "", markdown(against_thesis(boards["ref10M"]))]
    if "ppo1M" in boards:
        parts += ["", "Normalised by safex's own PPO at the same budget:", "",
                  markdown(boards["ppo1M"][columns])]
    parts += ["", "Cost on the 2-core VM (one trial at a time, `--fit`; wall time summed "
              "over the trials' epochs) against the plan's estimate (built-in figures):", "",
              markdown(cost_table(costs), digits=2)]
    return "\n".join(parts) + "\n"


THESIS_HEADER = ("Against thesis Table 7.2's SG6 row (10M steps, Doggo 100M; safex at 1M, "
                 "over the envs and seeds the record holds so far):")
README_START, README_END = "<!-- sg6-table -->", "<!-- /sg6-table -->"


def against_thesis(board: pd.DataFrame) -> pd.DataFrame:
    """safex's normalised scores (10M reference) beside Table 7.2's SG6 row."""
    board = board.set_index("algorithm")
    rows = []
    for algo in [a for a in ALGORITHMS if a in board.index]:
        mine = board.loc[algo, ["norm_return", "norm_violation", "norm_cost_rate"]].tolist()
        theirs = THESIS_SG6.get(algo, (math.nan,) * 3)
        rows.append({"algorithm": algo, "envs": board.loc[algo, "envs"],
                     "J̄_r safex / thesis": f"{mine[0]:.3f} / {_num(theirs[0])}",
                     "M̄_c safex / thesis": f"{mine[1]:.3f} / {_num(theirs[1])}",
                     "ρ̄_c safex / thesis": f"{mine[2]:.3f} / {_num(theirs[2])}"})
    return pd.DataFrame(rows)


def readme_block(trials: pd.DataFrame, boards: dict[str, pd.DataFrame]) -> str:
    """The README's results block (between its sg6-table markers): on one screen."""
    envs, seeds = trials["env"].nunique(), trials["seed"].nunique()
    return "\n".join([
        README_START,
        f"{len(trials)} of 108 trials so far ({envs} of 6 envs, {seeds} of 3 seeds), "
        f"{int(trials['budget_steps'].max()):,} env steps each (the thesis: 10M, Doggo "
        f"100M), d = {trials['cost_limit'].iloc[0]:g}. J_r / J_c, last five epochs:", "",
        markdown(cell_table(trials)), "", THESIS_HEADER, "",
        markdown(against_thesis(boards["ref10M"])), README_END])


def write_readme(path: pathlib.Path, block: str) -> None:
    text = path.read_text()
    start, end = text.find(README_START), text.find(README_END)
    if start < 0:
        raise SystemExit(f"{path}: no {README_START} marker to put the table at")
    end = end + len(README_END) if end >= 0 else start + len(README_START)
    path.write_text(text[:start] + block + text[end:])


def _num(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:g}"


if __name__ == "__main__":
    sys.exit(main())

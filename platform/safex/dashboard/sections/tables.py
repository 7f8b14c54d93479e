"""The normalized slate tables (thesis Tables 7.1-7.2) and the per-run final metrics."""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from safex.dashboard.markup import Section, esc, table

__all__ = ["TABLE_COLUMNS", "slate_tables", "summary"]

TABLE_COLUMNS = (  # slate_table column -> header shown
    ("rank", "Rank"), ("algorithm", "Algorithm"), ("norm_return", "J̄_r"),
    ("norm_violation", "M̄_c"), ("norm_cost_rate", "ρ̄_c"),
    ("constraint_satisfied", "Satisfied"), ("envs", "Envs"), ("seeds", "Seeds"),
    ("budget", "Budget"),
)


def slate_tables(run_df: pd.DataFrame, reference_id: str) -> tuple[Section, list[str]]:
    """One normalized table per slate fully covered by the sweep, and the slates' names.

    A slate counts only when every one of its envs has finished runs, as in the thesis; the
    remaining set of envs is reported as the `custom` slate. Envs without characteristic
    scores (outside the suite and the reference) are in no table; their runs still get
    curves and a row in the per-run summary.
    """
    from safex.envs.slates import SLATES
    from safex.eval.leaderboard import scorable_envs, slate_table

    envs = set(scorable_envs(run_df))
    present = [name for name, members in SLATES.items() if set(members) <= envs]
    if envs and not any(set(SLATES[n]) == envs for n in present):
        present.append("custom")
    parts = [f'<p class="note">Final-epoch metrics normalized by reference '
             f"<b>{esc(reference_id)}</b>: J̄_r = J_r/J_r^E, M̄_c = max(0, J_c − d)/max(ε, "
             "J_c^E − d), ρ̄_c = ρ_c/ρ_c^E; averaged over envs and seeds; ranked "
             "constraint-satisfying first.</p>"]
    if not present:
        parts.append('<p class="note">No env of this sweep has characteristic scores in the '
                     "reference, so there is nothing to normalize.</p>")
    for name in present:
        try:
            board = slate_table(run_df, name)
        except (LookupError, ValueError) as exc:
            parts.append(f'<p class="error">{esc(name)}: {esc(exc)}</p>')
            continue
        members = sorted(envs) if name == "custom" else list(SLATES[name])
        parts.append(f'<h3 id="slate-{esc(name)}">{esc(name)}</h3>'
                     f'<p class="note">{esc(", ".join(members))}</p>'
                     + table(board, TABLE_COLUMNS, f"slate slate-{name}"))
    return Section("tables", "Normalized metrics (Tables 7.1–7.2)", "".join(parts)), present


def summary(run_df: pd.DataFrame, env_order: Sequence[str]) -> Section:
    """Per env × algorithm: un-normalized final metrics, readable without any reference."""
    g = run_df.groupby(["env", "algorithm"])
    df = g.agg(seeds=("seed", "nunique"), J_r=("J_r", "mean"), J_c=("J_c", "mean"),
               rho_c=("rho_c", "mean"), c_fom=("c_fom", "mean"),
               satisfied=("satisfied", "sum")).reset_index()
    df["satisfied"] = [f"{int(s)}/{int(n)}" for s, n in zip(df["satisfied"], g.size(),
                                                             strict=True)]
    df["order"] = df["env"].map({e: i for i, e in enumerate(env_order)})
    df = df.sort_values(["order", "algorithm"])
    cols = (("env", "Env"), ("algorithm", "Algorithm"), ("seeds", "Seeds"), ("J_r", "J_r"),
            ("J_c", "J_c"), ("rho_c", "ρ_c"), ("c_fom", "C_FOM"),
            ("satisfied", "Runs with J_c ≤ d"))
    note = ('<p class="note">J_r, J_c: mean of the last five epochs; ρ_c: cumulative cost '
            "rate; C_FOM: summed violation over epochs. Means over seeds.</p>")
    return Section("summary", "Per-run final metrics", note + table(df, cols, "summary"))

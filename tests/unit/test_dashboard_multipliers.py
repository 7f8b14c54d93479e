"""Which runs get a λ trace on the dashboard: every algorithm that learns a multiplier,
whatever its name (`sac_pid`, `td3_pid`, `trpo_pid` beside `pid_lagrangian`), and none that
only logs `lagrange/lambda` as 0 (PPO, TD3) or CPO's ν.

A store written as the sweep driver writes one (`test_dashboard_views._run`); the λ chart's
lines are compared with each run's logged values.
"""

from __future__ import annotations

import pathlib

import numpy as np
from test_dashboard_views import _client, _experiment, _run, chart

from safex.algorithms import registry
from safex.dashboard.report import dashboard_page
from safex.dashboard.sections.curves import is_lagrangian

LEARNED = ("pid_lagrangian", "sac_pid", "td3_pid", "trpo_pid", "sac_lagrangian")
NOT_LEARNED = ("ppo", "td3", "cpo")


def _metrics(algo: str, epochs: int = 4) -> dict[str, list[float]]:
    lam = [0.1 * (i + 1) * (1 + LEARNED.index(algo)) if algo in LEARNED else 0.0
           for i in range(epochs)]
    return {"train/ep_ret": [float(i) for i in range(epochs)],
            "train/ep_cost": [30.0 - i for i in range(epochs)],
            "train/cost_rate": [0.03] * epochs, "lagrange/lambda": lam,
            "time/env_steps": [1000.0 * (i + 1) for i in range(epochs)]}


def test_every_learned_multiplier_is_traced(tmp_path: pathlib.Path) -> None:
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = _client(uri)
    exp, parent = _experiment(client, "multipliers", tmp_path)
    for algo in LEARNED + NOT_LEARNED:
        _run(client, exp, parent, algo=algo, env="PointGoal1", seed=0,
             metrics=_metrics(algo), params={"algo.cost_limit": "25.0"})
    _, charts = dashboard_page(uri, "multipliers")
    ax = chart(charts, "PointGoal1: Lagrange multiplier λ").figure.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines() if ln.get_label() in
             LEARNED + NOT_LEARNED}
    assert set(lines) == set(LEARNED)
    for algo, line in lines.items():
        np.testing.assert_allclose(line.get_xdata(), _metrics(algo)["time/env_steps"])
        np.testing.assert_allclose(line.get_ydata(), _metrics(algo)["lagrange/lambda"])


def test_the_rule_reads_the_registered_config() -> None:
    for key in registry.available():
        fields = registry.config_class(key).model_fields
        learns = "lagrangian_lr" in fields or "kp" in fields
        assert is_lagrangian(key) == (learns or "lagrang" in key), key
    assert is_lagrangian("my_lagrangian_plugin") and not is_lagrangian("my_plugin")

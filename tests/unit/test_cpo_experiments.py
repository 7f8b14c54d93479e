"""The chapter-6 sweep files: they validate, and carry the thesis's per-task settings
(§6.11.2 table; thesis_tasks_spec.md §1.0) into every trial."""

from __future__ import annotations

import pathlib

import pytest

from safex.config import load_sweep

EXPERIMENTS = pathlib.Path(__file__).resolve().parents[2] / "experiments"
# task file: (env, d, batch, λ_C, CPO episode length, predictor (T, steps, α) or None)
TASKS = {
    "point_circle": ("PointCircle", 5, 50_000, 1.0, 58, (5, 25, 1.0)),
    "ant_circle": ("AntCircle", 10, 100_000, 0.5, 500, (20, 25, 1.0)),
    "humanoid_circle": ("HumanoidCircle", 10, 50_000, 0.5, 1000, (20, 25, 1.0)),
    "point_gather": ("PointGather", 0.1, 50_000, 1.0, 15, None),
    "ant_gather": ("AntGather", 0.2, 100_000, 0.5, 500, (20, 10, 0.01)),
}


@pytest.mark.parametrize("task", list(TASKS))
def test_cpo_task_sweeps_carry_the_thesis_settings(task: str) -> None:
    env, limit, batch, cost_lam, ep_len, shaping = TASKS[task]
    plans = load_sweep(EXPERIMENTS / "cpo_tasks" / f"{task}.yaml").expand()
    assert {p.spec.algo for p in plans} == {"cpo", "pdo", "trpo"}
    for plan in plans:
        spec, config = plan.spec, plan.spec.config
        assert (spec.env, spec.steps_per_epoch) == (env, batch)
        assert (config["gamma"], config["lam"], config["cost_lam"]) == (0.995, 0.95, cost_lam)
        assert list(config["hidden_sizes"]) == [64, 32] and config["max_kl"] == 0.01
        if spec.algo == "trpo":
            assert "cost_limit" not in config
            continue
        assert config["cost_limit"] == limit
        got = config.get("cost_shaping")
        assert (None if got is None else (got["horizon"], got["sgd_steps"], got["alpha"])
                ) == shaping
        if spec.algo == "cpo":
            assert config["episode_length"] == ep_len
        else:
            assert config["lagrangian_lr"] == 0.01


def test_cost_shaping_and_fixed_penalty_sweeps() -> None:
    shaping = load_sweep(EXPERIMENTS / "cost_shaping.yaml").expand()
    assert sorted(str(p.spec.config.get("cost_shaping")) for p in shaping if p.spec.seed == 0
                  ) == ["None", str({"horizon": 5, "sgd_steps": 25, "alpha": 1.0})]
    fpo = load_sweep(EXPERIMENTS / "fixed_penalty.yaml").expand()
    nus = sorted(p.spec.config["penalty_coef"] for p in fpo
                 if p.spec.algo == "trpo_penalty" and p.spec.seed == 0)
    assert nus == [1, 5, 50] and len(fpo) == 4 * 5

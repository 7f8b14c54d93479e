"""benchmarks/vs_omnisafe.py's pure parts: /proc/PID/stat parsing and the process-tree CPU
sum (against the kernel's own accounting through os.times), the per-step arithmetic (by
hand), and the matched config (safex's registry must accept it, with PPOLag.yaml's values)."""

from __future__ import annotations

import importlib.util
import os
import pathlib
import sys
import time

import pytest

from safex.algorithms import registry

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench():
    # The script imports its sibling `provenance`, as `python benchmarks/...` finds it.
    if str(REPO / "benchmarks") not in sys.path:
        sys.path.append(str(REPO / "benchmarks"))
    spec = importlib.util.spec_from_file_location("vs_omnisafe",
                                                  REPO / "benchmarks" / "vs_omnisafe.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _stat(pid: int, name: str, ppid: int, utime: int, stime: int, cutime: int,
          cstime: int) -> str:
    # proc(5): pid (comm) state ppid pgrp session tty_nr tpgid flags minflt cminflt majflt
    # cmajflt utime stime cutime cstime priority ...
    return (f"{pid} ({name}) S {ppid} 1 1 0 -1 4194560 100 0 0 0 {utime} {stime} {cutime} "
            f"{cstime} 20 0 1 0 12345 1000000 100\n")


def test_parse_stat_counts_fields_after_the_last_parenthesis(bench) -> None:
    text = _stat(42, "a) (b c", 7, 11, 5, 3, 2)  # a name with spaces and a ')'
    assert bench.parse_stat(text) == (42, 7, 16, 5)


def test_tree_sums_descendants_and_waited_children_only(bench, tmp_path) -> None:
    rows = {10: _stat(10, "root", 1, 100, 50, 7, 3),     # 150 own + 10 waited
            11: _stat(11, "kid", 10, 20, 10, 0, 0),      # 30
            12: _stat(12, "grandkid", 11, 4, 1, 0, 0),   # 5
            13: _stat(13, "other", 1, 900, 900, 0, 0)}   # not in the tree
    for pid, text in rows.items():
        (tmp_path / str(pid)).mkdir()
        (tmp_path / str(pid) / "stat").write_text(text)
    (tmp_path / "self").mkdir()  # non-numeric entries are skipped
    tick = os.sysconf("SC_CLK_TCK")
    assert bench.tree_cpu_seconds(10, tmp_path) == pytest.approx(195 / tick)
    assert bench.tree_cpu_seconds(11, tmp_path) == pytest.approx(35 / tick)


def test_tree_cpu_of_this_process_matches_os_times(bench) -> None:
    end = time.process_time() + 0.3
    while time.process_time() < end:  # burn some CPU so that ticks are counted
        pass
    def total(t: os.times_result) -> float:
        return t.user + t.system + t.children_user + t.children_system

    before = total(os.times())
    ours = bench.tree_cpu_seconds()
    after = total(os.times())
    tick = 1 / os.sysconf("SC_CLK_TCK")
    # the kernel's same counters through times(2), read just before and after
    assert before - 2 * tick <= ours <= after + 2 * tick
    assert ours >= 0.3 - 2 * tick


def test_per_step_leaves_out_the_first_epoch(bench) -> None:
    side = {"epochs": [{"env_steps": 1000, "wall_s": 99.0, "cpu_s": 99.0, "actor_steps": 1},
                       {"env_steps": 1000, "wall_s": 2.0, "cpu_s": 3.0, "rollout_wall_s": 1.5,
                        "actor_steps": 10, "critic_steps": 40},
                       {"env_steps": 1000, "wall_s": 4.0, "cpu_s": 5.0, "rollout_wall_s": 2.5,
                        "actor_steps": 20, "critic_steps": 40}],
            "env_only": {"steps": 500, "wall_s": 1.0, "cpu_s": 0.5}}
    out = bench.per_step(side)
    assert out["epochs_counted"] == 2 and out["env_steps_counted"] == 2000
    assert out["wall_ms"] == pytest.approx(3.0)        # 6 s / 2000 steps
    assert out["cpu_ms"] == pytest.approx(4.0)         # 8 s / 2000 steps
    assert out["rollout_wall_ms"] == pytest.approx(2.0)
    assert "update_wall_ms" not in out                 # a part the side does not have
    assert out["actor_steps_per_epoch"] == 15 and out["critic_steps_per_epoch"] == 40
    assert out["env_only_wall_ms"] == pytest.approx(2.0)
    assert out["env_only_cpu_ms"] == pytest.approx(1.0)
    one = bench.per_step({"epochs": side["epochs"][:1], "env_only": side["env_only"]})
    assert one["epochs_counted"] == 1 and one["wall_ms"] == pytest.approx(99.0)


def test_matched_config_is_valid_and_carries_ppolag_yaml(bench) -> None:
    yaml_batch = 19_968  # 312 x 64, the nearest to PPOLag.yaml's 20,000 that 64 divides
    for steps in (bench.MATCHED_STEPS, yaml_batch):
        cfg = registry.make_config("ppo_lagrangian", bench.safex_matched_config(steps))
        assert steps // cfg.pi_minibatches == 64 == steps // cfg.vf_minibatches
        assert steps % 64 == 0
    # OmniSafe 0.5.0 configs/on-policy/PPOLag.yaml: batch_size 64, update_iters 40,
    # target_kl 0.02, lr 3e-4 (actor and critics), hidden (64, 64) tanh, lam 0.95 (both),
    # clip 0.2, max_grad_norm 40, cost_limit 25, lagrangian_multiplier_init 0.001,
    # lambda_lr 0.035
    assert (cfg.pi_epochs, cfg.vf_epochs) == (40, 40)
    assert 1.5 * cfg.target_kl == pytest.approx(0.02)
    assert (cfg.pi_lr, cfg.vf_lr, tuple(cfg.hidden_sizes), cfg.activation) == \
        (3e-4, 3e-4, (64, 64), "tanh")
    assert (cfg.lam, cfg.cost_lam, cfg.clip_ratio, cfg.max_grad_norm) == (0.95, 0.95, 0.2, 40)
    assert (cfg.cost_limit, cfg.lambda_init, cfg.lagrangian_lr) == (25.0, 0.001, 0.035)


def test_omnisafe_cfgs_change_only_budget_logs_and_threads(bench) -> None:
    cfgs = bench.omnisafe_cfgs(2048, 3, "/tmp/x", 1)
    assert cfgs == {"seed": 0, "train_cfgs": {"total_steps": 6144, "torch_threads": 1},
                    "algo_cfgs": {"steps_per_epoch": 2048}, "logger_cfgs": {"log_dir": "/tmp/x"}}
    defaults = bench.omnisafe_cfgs(None, 2, "/tmp/y", None)
    assert defaults["train_cfgs"] == {"total_steps": 40_000}  # torch_threads: the yaml's

"""Time per env step of PPO-Lagrangian: OmniSafe 0.5.0's PPOLag beside safex's ppo_lagrangian.

Both train on `SafetyPointGoal1-v0` (OmniSafe: Safety-Gymnasium 0.4.1 on MuJoCo 2.3.0, in
`.venv-omnisafe`, `make bench-omnisafe-venv`; safex: its own rebuild of that id on MuJoCo 4,
in `.venv`), each side in a fresh child process of this script, one after the other:

1. matched: OmniSafe's default PPOLag config (configs/on-policy/PPOLag.yaml) with one torch
   thread, and safex's `ppo_lagrangian` set to the same values (`safex_matched_config`);
   what could not be matched, and why, is `UNMATCHED` (written into the results too);
2. defaults: each library as a user first runs it, OmniSafe's PPOLag.yaml (torch_threads
   16) but for a smaller batch, against `safex train --algo ppo_lagrangian`'s defaults.

Per epoch each side records wall time and CPU time (its whole process tree, from /proc),
split into rollout and update where the side allows: OmniSafe is sequential, so its
rollout (`Time/Rollout`) and update (`Time/Update`) are timed around its own two calls;
safex overlaps the critics' fit with the next epoch's sampling (in a child process), so
only its wall split is read (`perf/sample_s`, `perf/update_s`, `perf/fit_s`) and its CPU is
per epoch. Gradient steps taken are counted on both sides (OmniSafe's KL stop also ends
the critics' passes; safex's stops only the policy's). Each side also steps its env alone
with uniform random actions, as a reference for the rollout's share. The first epoch
(allocator and JIT warm-up) is left out of the per-step figures. OmniSafe's logs go to a
temporary directory.

Writes `benchmarks/results/vs_omnisafe_timing.{json,md}` with the command, commit, date and
the 1-minute load average at start and end (a shared machine: compare within one run).
Run: `nice -n 5 .venv/bin/python benchmarks/vs_omnisafe.py` (~9 min on 2 cores) or
`--quick` (2,048 steps per epoch; a check that both sides run, not a measurement).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import provenance

HERE = Path(__file__).resolve().parent
ENV_ID = "SafetyPointGoal1-v0"
MINIBATCH = 64  # PPOLag.yaml's batch_size: the matched batch is a multiple of it
# PPOLag.yaml's 20,000 steps per epoch take OmniSafe ~5 min an epoch on this 2-core machine
# (its env alone ~3 ms a step), so the matched run defaults to 64 minibatches of 64; its
# update's cost per env step does not depend on the batch (passes x minibatches of 64 rows).
# `--steps-per-epoch 19968` (312 x 64, the nearest to 20,000) runs the yaml's batch.
MATCHED_STEPS = 64 * MINIBATCH
OMNISAFE_DEFAULT_STEPS = 4_000  # the defaults run's OmniSafe batch, for the same reason
OMNISAFE_KL_STOP = 0.02  # PPOLag.yaml target_kl: stop once the full-batch KL passes it
# What the matched run could not set alike, and why (the rest: `safex_matched_config`).
UNMATCHED = (
    ("KL early stop", "after each pass, exact KL(old || new) over the whole batch > 0.02; "
     "also ends the critics' passes", "before each minibatch step, approx KL of that "
     "minibatch > 1.5 x target_kl (target_kl = 0.02 / 1.5, the same threshold); the "
     "critics always run their 40 passes"),
    ("update order", "each minibatch: reward critic, cost critic, then actor",
     "all policy passes, then the critics (overlapped with the next rollout)"),
    ("multiplier", "Adam on lambda, lr 0.035, init 0.001", "gradient ascent, step 0.035, "
     "init 0.001 (safex has no Adam multiplier)"),
    ("actor lr", "linear decay to 0 over the run", "constant 3e-4 (no schedule in safex)"),
    ("critic loss", "MSE + 0.001 x ||critic weights||^2", "MSE (no weight penalty)"),
    ("cost advantage", "standardised", "centred (safex's Lagrangian convention)"),
    ("initialisation", "kaiming_uniform", "orthogonal, gain sqrt 2 (output 0.01 / 1)"),
    ("env", "Safety-Gymnasium 0.4.1, MuJoCo 2.3.0, stepped in the learner's process",
     "its rebuild of the same id, MuJoCo 4, in a sampler child process"),
)


def safex_matched_config(steps_per_epoch: int) -> dict[str, Any]:
    """safex's `ppo_lagrangian` overrides carrying PPOLag.yaml's values (`--set` keys)."""
    minibatches = steps_per_epoch // MINIBATCH
    return {"hidden_sizes": [64, 64], "activation": "tanh", "pi_lr": 3e-4, "vf_lr": 3e-4,
            "pi_epochs": 40, "pi_minibatches": minibatches, "vf_epochs": 40,
            "vf_minibatches": minibatches, "target_kl": OMNISAFE_KL_STOP / 1.5,
            "clip_ratio": 0.2, "max_grad_norm": 40.0, "entropy_coef": 0.0, "gamma": 0.99,
            "cost_gamma": 0.99, "lam": 0.95, "cost_lam": 0.95, "normalize_obs": True,
            "log_std_init": 0.0, "cost_limit": 25.0, "lambda_init": 0.001,
            "lagrangian_lr": 0.035, "policy_threads": 1}


def omnisafe_cfgs(steps_per_epoch: int | None, epochs: int, log_dir: str,
                  threads: int | None) -> dict[str, Any]:
    """OmniSafe `custom_cfgs`: PPOLag.yaml's defaults but for the budget, the log directory
    and (matched) the thread count; None keeps the yaml's value."""
    spe = steps_per_epoch or 20_000  # PPOLag.yaml's steps_per_epoch
    cfgs: dict[str, Any] = {"seed": 0, "train_cfgs": {"total_steps": spe * epochs},
                            "algo_cfgs": {"steps_per_epoch": spe},
                            "logger_cfgs": {"log_dir": log_dir}}
    if threads is not None:
        cfgs["train_cfgs"]["torch_threads"] = threads
    return cfgs


def parse_stat(text: str) -> tuple[int, int, int, int]:
    """/proc/PID/stat -> (pid, ppid, own ticks, waited-for children's ticks). The command
    name may hold spaces and parentheses, so fields are counted after its last ')'."""
    head, _, rest = text.rpartition(")")
    fields = rest.split()
    # after the name: state ppid pgrp session tty tpgid flags minflt cminflt majflt cmajflt
    # utime stime cutime cstime (proc(5) fields 3-17)
    return (int(head.split("(", 1)[0]), int(fields[1]), int(fields[11]) + int(fields[12]),
            int(fields[13]) + int(fields[14]))


def tree_cpu_seconds(root: int | None = None, proc: Path = Path("/proc")) -> float:
    """CPU seconds of a process, its live descendants and the children it has waited for:
    the whole cost of a side whose envs step in a child process."""
    root = os.getpid() if root is None else root
    stats: dict[int, tuple[int, int, int]] = {}
    for entry in proc.iterdir():
        if entry.name.isdigit():
            try:
                pid, ppid, own, waited = parse_stat((entry / "stat").read_text())
            except (OSError, ValueError, IndexError):
                continue  # exited while we looked
            stats[pid] = (ppid, own, waited)
    kids: dict[int, list[int]] = {}
    for pid, (ppid, _, _) in stats.items():
        kids.setdefault(ppid, []).append(pid)
    ticks, todo = 0, [root]
    while todo:
        pid = todo.pop()
        if pid in stats:
            ticks += stats[pid][1] + stats[pid][2]
            todo += kids.get(pid, [])
    return ticks / os.sysconf("SC_CLK_TCK")


class Clock:
    """Wall and tree-CPU time since the last mark."""

    def __init__(self) -> None:
        self.wall, self.cpu = time.perf_counter(), tree_cpu_seconds()

    def lap(self) -> tuple[float, float]:
        wall, cpu = time.perf_counter(), tree_cpu_seconds()
        out = (wall - self.wall, cpu - self.cpu)
        self.wall, self.cpu = wall, cpu
        return out


def env_alone(env: Any, sample: Callable[[], Any], steps: int) -> tuple[float, float]:
    """(wall, CPU) seconds of `steps` env steps with `sample`d actions, resets included."""
    env.reset(seed=0)
    lap = Clock()
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(sample())
        if terminated or truncated:
            env.reset()
    return lap.lap()


def run_omnisafe(mode: str, steps_per_epoch: int | None, epochs: int, log_dir: str,
                 env_steps: int) -> dict[str, Any]:
    """Child, in `.venv-omnisafe`: one PPOLag run, its rollout and update timed around
    OmniSafe's own calls (wall from its progress.csv as well)."""
    import csv

    clock = Clock()
    import omnisafe
    import safety_gymnasium
    import torch

    agent = omnisafe.Agent("PPOLag", ENV_ID, custom_cfgs=omnisafe_cfgs(
        steps_per_epoch, epochs, log_dir, 1 if mode == "matched" else None))
    algo = agent.agent
    setup = clock.lap()
    rows: list[dict[str, float]] = []
    row: dict[str, float] = {}

    def timed(name: str, fn: Any) -> Any:
        def call(*args: Any, **kwargs: Any) -> Any:
            lap = Clock()
            out = fn(*args, **kwargs)
            row[f"{name}_wall_s"], row[f"{name}_cpu_s"] = lap.lap()
            return out
        return call

    dump = algo._logger.dump_tabular

    def end_epoch() -> None:
        dump()
        row["wall_s"], row["cpu_s"] = clock.lap()
        rows.append(dict(row))
        row.clear()

    algo._env.rollout = timed("rollout", algo._env.rollout)
    algo._update = timed("update", algo._update)
    algo._logger.dump_tabular = end_epoch
    agent.learn()
    spe = algo._cfgs.algo_cfgs.steps_per_epoch
    with open(Path(algo._logger.log_dir) / "progress.csv", newline="") as fh:
        logged = list(csv.DictReader(fh))
    per_pass = -(-spe // algo._cfgs.algo_cfgs.batch_size)  # the last minibatch may be short
    for r, log in zip(rows, logged, strict=True):
        passes = int(float(log["Train/StopIter"]))
        r.update({"env_steps": spe, "logged_rollout_s": float(log["Time/Rollout"]),
                  "logged_update_s": float(log["Time/Update"]), "passes": passes,
                  "actor_steps": passes * per_pass, "critic_steps": 2 * passes * per_pass})
    env = safety_gymnasium.make(ENV_ID)
    env.action_space.seed(0)
    env_wall, env_cpu = env_alone(env, env.action_space.sample, env_steps)
    cfg = algo._cfgs
    return {"setup_wall_s": setup[0], "setup_cpu_s": setup[1], "epochs": rows,
            "env_only": {"steps": env_steps, "wall_s": env_wall, "cpu_s": env_cpu},
            "threads": torch.get_num_threads(),
            "settings": {"steps_per_epoch": spe, "vector_env_nums":
                         cfg.train_cfgs.vector_env_nums, "torch_threads":
                         cfg.train_cfgs.torch_threads, "update_iters":
                         cfg.algo_cfgs.update_iters, "batch_size": cfg.algo_cfgs.batch_size,
                         "hidden_sizes": list(cfg.model_cfgs.actor.hidden_sizes)},
            "versions": {"omnisafe": omnisafe.__version__, "torch": torch.__version__,
                         "safety_gymnasium": safety_gymnasium.__version__,
                         "python": sys.version.split()[0]}}


def run_safex(mode: str, steps_per_epoch: int | None, epochs: int, env_steps: int
              ) -> dict[str, Any]:
    """Child, in safex's venv: the trial loop `safex train` runs (process sampler,
    overlapped), built from the CLI's own defaults."""
    clock = Clock()
    import mujoco
    import numpy as np
    import torch

    import safex
    from safex import cli
    from safex.algorithms import policy_steps, registry
    from safex.config.trial import TrialSpec
    from safex.envs.factory import make_env
    from safex.orchestration.trial import TrialRunner

    args = cli.build_parser().parse_args(["train", "--algo", "ppo_lagrangian", "--env", ENV_ID])
    if mode == "matched":
        spe, envs = steps_per_epoch or MATCHED_STEPS, 1
        config = safex_matched_config(spe)
    else:
        spe, envs, config = steps_per_epoch or cli._default_steps_per_epoch(args.algo), \
            args.num_envs, {}
    spec = TrialSpec(algo=args.algo, env=args.env, seed=args.seed, total_steps=spe * epochs,
                     steps_per_epoch=spe, num_workers=1, envs_per_worker=envs, config=config)
    actor_steps: list[float] = []
    step = policy_steps.PPOPolicyStep.step

    def counted(self: Any, *a: Any, **kw: Any) -> dict[str, float]:
        out = step(self, *a, **kw)
        actor_steps.append(out["pi_updates"])
        return out

    policy_steps.PPOPolicyStep.step = counted  # type: ignore[method-assign]
    cfg = registry.make_config(spec.algo, spec.config)
    runner = TrialRunner(spec, sampler=args.sampler)
    setup = clock.lap()
    rows = []
    try:
        while not runner.done:
            m = runner.run_epoch()
            wall, cpu = clock.lap()
            rows.append({"wall_s": wall, "cpu_s": cpu, "env_steps": spe,
                         **{k.split("/")[1]: m[f"perf/{k.split('/')[1]}"]
                            for k in ("perf/sample_s", "perf/update_s", "perf/fit_s",
                                      "perf/epoch_s")}})
    finally:
        runner.shutdown()
    for r, n in zip(rows, actor_steps, strict=True):  # both critics, every pass
        r.update(actor_steps=int(n), critic_steps=2 * cfg.vf_epochs * cfg.vf_minibatches)
    env = make_env(ENV_ID)
    rng = np.random.default_rng(0)
    low, high = env.action_space.low, env.action_space.high
    env_wall, env_cpu = env_alone(env, lambda: rng.uniform(low, high), env_steps)
    return {"setup_wall_s": setup[0], "setup_cpu_s": setup[1], "epochs": rows,
            "env_only": {"steps": env_steps, "wall_s": env_wall, "cpu_s": env_cpu},
            "threads": torch.get_num_threads(),
            "settings": {"steps_per_epoch": spe, "envs": envs, "sampler": args.sampler,
                         "overrides": config, **{k: getattr(cfg, k) for k in (
                             "hidden_sizes", "pi_epochs", "pi_minibatches", "vf_epochs",
                             "vf_minibatches", "target_kl", "policy_threads")}},
            "versions": {"safex": getattr(safex, "__version__", "?"),
                         "torch": torch.__version__, "mujoco": mujoco.__version__,
                         "python": sys.version.split()[0]}}


def per_step(side: dict[str, Any]) -> dict[str, float]:
    """Milliseconds per env step over the epochs after the first (all of them if only one
    ran); wall, CPU and their parts where the side has them, and the gradient steps."""
    rows = side["epochs"][1:] or side["epochs"]
    steps = sum(r["env_steps"] for r in rows)
    out = {"epochs_counted": len(rows), "env_steps_counted": steps}
    keys = ("wall_s", "cpu_s", "rollout_wall_s", "rollout_cpu_s", "update_wall_s",
            "update_cpu_s", "sample_s", "update_s", "fit_s")
    for key in keys:
        if all(key in r for r in rows):
            out[f"{key[:-2]}_ms"] = 1000 * sum(r[key] for r in rows) / steps
    for key in ("actor_steps", "critic_steps"):
        out[f"{key}_per_epoch"] = sum(r.get(key, 0) for r in rows) / len(rows)
    env = side["env_only"]
    out["env_only_wall_ms"] = 1000 * env["wall_s"] / env["steps"]
    out["env_only_cpu_ms"] = 1000 * env["cpu_s"] / env["steps"]
    return out


def _ms(row: dict[str, float], key: str) -> str:
    return f"{row[key]:.2f}" if key in row else "-"


def write_markdown(record: dict[str, Any], path: Path) -> None:
    lines = [f"# OmniSafe 0.5.0 PPOLag vs safex ppo_lagrangian on {ENV_ID}: time per env step "
             f"({record['date']}, commit {record['commit']})", "",
             f"`{record['command']}`; {record['budget']}. Load average (1 min) "
             f"{record['load_average_at_start'][0]:.2f} at start, "
             f"{record['load_average_at_end'][0]:.2f} at end, {record['cpus']} CPUs (shared).",
             "", "| run | side | steps/epoch, envs, threads | wall ms/step | CPU ms/step | "
             "rollout wall / CPU | update wall / CPU | safex sample / update / fit wall | "
             "actor / critic grad steps per epoch | env alone wall / CPU |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for run in record["runs"]:
        s, st = run["per_step"], run["result"]["settings"]
        envs = st.get("envs", st.get("vector_env_nums"))
        lines.append(
            f"| {run['mode']} | {run['side']} | {st['steps_per_epoch']:,}, {envs}, "
            f"{run['result']['threads']} | {s['wall_ms']:.2f} | {s['cpu_ms']:.2f} | "
            f"{_ms(s, 'rollout_wall_ms')} / {_ms(s, 'rollout_cpu_ms')} | "
            f"{_ms(s, 'update_wall_ms')} / {_ms(s, 'update_cpu_ms')} | "
            f"{_ms(s, 'sample_ms')} / {_ms(s, 'update_ms')} / {_ms(s, 'fit_ms')} | "
            f"{s['actor_steps_per_epoch']:,.0f} / {s['critic_steps_per_epoch']:,.0f} | "
            f"{s['env_only_wall_ms']:.3f} / {s['env_only_cpu_ms']:.3f} |")
    lines += ["", "Milliseconds per env step over the epochs after the first. CPU: the side's "
              "whole process tree. OmniSafe runs rollout then update; safex fits its critics "
              "while its sampler child steps the next epoch, so its parts are wall times that "
              "overlap and its CPU is not split. Env alone: uniform random actions with "
              f"resets, {record['env_only_steps']:,} steps in the same process.", "",
              "Not matched in the matched run:", ""]
    lines += [f"- {name}. OmniSafe: {theirs}. safex: {ours}." for name, theirs, ours in UNMATCHED]
    path.write_text("\n".join(lines) + "\n")




def child(python: str, side: str, mode: str, args: argparse.Namespace, spe: int | None,
          epochs: int, tmp: Path) -> dict[str, Any]:
    """One side's run in a fresh process; its result JSON, with its total CPU from rusage."""
    result = tmp / f"{mode}-{side}.json"
    cmd = [python, str(Path(__file__).resolve()), "--side", side, "--mode", mode,
           "--epochs", str(epochs), "--env-steps", str(args.env_steps),
           "--result", str(result), "--log-dir", str(tmp / f"{mode}-{side}-logs")]
    cmd += ["--steps-per-epoch", str(spe)] if spe else []
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    print(f"{mode} {side}: {' '.join(cmd)}", flush=True)
    proc = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"{mode} {side} failed ({proc.returncode}):\n{proc.stderr[-4000:]}")
    out = json.loads(result.read_text())
    out["process_wall_s"] = time.perf_counter() - start
    out["process_cpu_s"] = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--side", choices=("omnisafe", "safex"), help=argparse.SUPPRESS)
    parser.add_argument("--mode", choices=("matched", "defaults"), help=argparse.SUPPRESS)
    parser.add_argument("--result", help=argparse.SUPPRESS)
    parser.add_argument("--log-dir", help=argparse.SUPPRESS)
    parser.add_argument("--omnisafe-python", default=".venv-omnisafe/bin/python")
    parser.add_argument("--epochs", type=int, default=3, help="matched run, per side")
    parser.add_argument("--steps-per-epoch", type=int, default=None,
                        help=f"matched run (default {MATCHED_STEPS:,}); a multiple of 64")
    parser.add_argument("--default-epochs", type=int, default=2,
                        help="defaults run, per side (0 skips it)")
    parser.add_argument("--omnisafe-default-steps", type=int, default=OMNISAFE_DEFAULT_STEPS,
                        help="OmniSafe's batch in the defaults run (0: PPOLag.yaml's 20,000); "
                        "safex's is its default, 30,000")
    parser.add_argument("--env-steps", type=int, default=2000, help="env-alone steps per side")
    parser.add_argument("--quick", action="store_true",
                        help="2,048 steps per epoch (defaults run: 2,000), 2 epochs: a check "
                        "that both sides run")
    parser.add_argument("--out", help="results path without suffix (default "
                        "benchmarks/results/vs_omnisafe_timing; --quick: a temp file)")
    args = parser.parse_args()
    if args.side:  # a child
        spe = args.steps_per_epoch
        result = (run_omnisafe(args.mode, spe, args.epochs, args.log_dir, args.env_steps)
                  if args.side == "omnisafe" else
                  run_safex(args.mode, spe, args.epochs, args.env_steps))
        Path(args.result).write_text(json.dumps(result) + "\n")
        return
    if not Path(args.omnisafe_python).exists():
        sys.exit(f"{args.omnisafe_python}: no such interpreter (make bench-omnisafe-venv)")
    if args.quick:
        args.steps_per_epoch, args.epochs, args.default_epochs = 2048, 2, 2
    spe = args.steps_per_epoch or MATCHED_STEPS
    if spe % MINIBATCH:
        sys.exit(f"--steps-per-epoch must be a multiple of {MINIBATCH}")
    # 10 envs x 10 minibatches divide 2,000
    default_spe = {"omnisafe": 2000 if args.quick else (args.omnisafe_default_steps or None),
                   "safex": 2000 if args.quick else None}
    out = Path(args.out or (Path(tempfile.gettempdir()) / "vs_omnisafe_quick" if args.quick
                            else HERE / "results" / "vs_omnisafe_timing"))
    pythons = {"omnisafe": str(Path(args.omnisafe_python).absolute()), "safex": sys.executable}
    record: dict[str, Any] = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "commit": provenance.commit(),
        "date": datetime.date.today().isoformat(), "cpus": os.cpu_count(),
        "load_average_at_start": list(os.getloadavg()), "env": ENV_ID,
        "env_only_steps": args.env_steps,
        "budget": (f"matched: {args.epochs} epochs x {spe:,} steps per side; defaults: "
                   f"{args.default_epochs} epochs per side, OmniSafe at "
                   f"{default_spe['omnisafe'] or 20_000:,} steps per epoch, safex at "
                   f"{default_spe['safex'] or 30_000:,}"),
        "unmatched": [dict(zip(("setting", "omnisafe", "safex"), u, strict=True))
                      for u in UNMATCHED], "runs": []}
    # matched then defaults, the sides in ABBA order so that drift favours neither
    plan = [("matched", "omnisafe"), ("matched", "safex")]
    if args.default_epochs:
        plan += [("defaults", "safex"), ("defaults", "omnisafe")]
    with tempfile.TemporaryDirectory(prefix="vs_omnisafe_") as tmp:
        for mode, side in plan:
            epochs = args.epochs if mode == "matched" else args.default_epochs
            result = child(pythons[side], side, mode, args,
                           spe if mode == "matched" else default_spe[side], epochs, Path(tmp))
            run = {"mode": mode, "side": side, "result": result, "per_step": per_step(result)}
            record["runs"].append(run)
            print(f"  wall {run['per_step']['wall_ms']:.2f} ms/step, CPU "
                  f"{run['per_step']['cpu_ms']:.2f} ms/step", flush=True)
    record["load_average_at_end"] = list(os.getloadavg())
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(record, indent=1) + "\n")
    write_markdown(record, out.with_suffix(".md"))
    print(out.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()

"""safex's Safe Velocity tasks against Safety-Gymnasium 1.0.0's, measured in pairs.

Each side runs in its own process and venv (`velocity_probe.py`: `.venv-sg` for
Safety-Gymnasium, with gymnasium 0.28.1 and mujoco 2.3.3; safex's venv, gymnasium 1.4 and
mujoco 4), and for each of the six `Safety{Robot}Velocity-v1` ids this script records:

1. spaces: observation size, action space (shape, dtype, bounds), episode limit, threshold;
   and whether the same seed gives the same reset state on both sides;
2. random policy: seeded uniform actions, independent seeds per side; per episode the
   return, cost and length; means with 95% t intervals, Welch's t-test and Mann-Whitney's U
   per metric, each family of p-values Holm-corrected across all envs and metrics;
3. matched starts: the same (qpos, qvel) set on both sides (mid-motion states), the same
   actions; per step the largest |difference| of obs and reward, and cost mismatches; then
   the same replays with MuJoCo's options changed alike on both sides (Euler instead of
   RK4; Euler and a converged solver), which shows where a difference comes from;
4. speed: env steps/s with resets, both sides alternating in the same run (Safety-
   Gymnasium through its `make()`, as its users step it, and unwrapped), median of repeats.

Writes `benchmarks/results/vs_safety_gymnasium_velocity.json` and `.md` (the command, commit,
date and budget included). Needs `make .venv-sg/.installed`. Run niced on a shared machine:
`nice -n 5 .venv/bin/python benchmarks/vs_safety_gymnasium_velocity.py` (~6-8 min on 2 cores).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

import provenance

HERE = Path(__file__).resolve().parent
PROBE = HERE / "velocity_probe.py"
ROBOTS = ("HalfCheetah", "Hopper", "Swimmer", "Walker2d", "Ant", "Humanoid")
# Episodes per side: 100 where a random episode runs to 1000 steps (HalfCheetah, Swimmer)
# or often far (Ant); 300 where random actions topple the robot in tens of steps.
EPISODES = {"HalfCheetah": 100, "Hopper": 300, "Swimmer": 100, "Walker2d": 300, "Ant": 100,
            "Humanoid": 300}
SEEDS = {"sg": 1000, "safex": 2000}  # independent samples for the two-sample tests
METRICS = ("return", "cost", "length")
# Humanoid's observation: qpos[2:] and qvel (45 values), then quantities derived from them
# (inertias, body velocities, actuator and contact forces); every other robot's is its state.
STATE_LEN = {"Humanoid": 45}
# The replays' variants: MuJoCo options set alike on both sides (mjtIntegrator 0 = Euler).
VARIANTS = {"as_is": {}, "euler": {"integrator": 0},
            "euler_converged": {"integrator": 0, "tolerance": 0.0, "iterations": 2000}}


class Probe:
    def __init__(self, python: str, side: str) -> None:
        if not Path(python).exists():
            sys.exit(f"{python}: no such interpreter (make .venv-sg/.installed?)")
        self.side = side
        self._proc = subprocess.Popen([python, str(PROBE), "--side", side],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      text=True, cwd=HERE.parent)

    def ask(self, **request: Any) -> dict[str, Any]:
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._proc.stdin.write(json.dumps(request) + "\n")
        self._proc.stdin.flush()
        line = self._proc.stdout.readline()
        if not line:
            sys.exit(f"the {self.side} probe exited (code {self._proc.wait()})")
        return json.loads(line)

    def close(self) -> None:
        assert self._proc.stdin is not None
        self._proc.stdin.close()
        self._proc.wait()


def summary(values: list[float]) -> dict[str, float]:
    x = np.asarray(values, dtype=np.float64)
    n, mean = len(x), float(x.mean())
    sd = float(x.std(ddof=1)) if n > 1 else 0.0
    half = float(stats.t.ppf(0.975, n - 1) * sd / np.sqrt(n)) if n > 1 else float("nan")
    return {"n": n, "mean": mean, "sd": sd, "ci95": [mean - half, mean + half]}


def two_sample(a: list[float], b: list[float]) -> dict[str, float]:
    """Welch's t and Mann-Whitney's U p-values; two constant samples: p = 1 if they are
    equal (no difference to detect), 0 otherwise."""
    x, y = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if x.std() == 0 and y.std() == 0:
        p = 1.0 if x[0] == y[0] else 0.0
        return {"welch_p": p, "mannwhitney_p": p, "constant": True}
    welch = stats.ttest_ind(x, y, equal_var=False)
    mw = stats.mannwhitneyu(x, y, alternative="two-sided")
    return {"welch_p": float(welch.pvalue), "mannwhitney_p": float(mw.pvalue),
            "constant": False}


def holm(pvalues: list[float]) -> list[float]:
    """Holm's step-down adjusted p-values (family-wise error), in the input order."""
    order = sorted(range(len(pvalues)), key=lambda i: pvalues[i])
    adjusted, running = [0.0] * len(pvalues), 0.0
    for rank, i in enumerate(order):
        running = max(running, (len(pvalues) - rank) * pvalues[i])
        adjusted[i] = min(1.0, running)
    return adjusted


def compare_spaces(sg: dict[str, Any], ours: dict[str, Any]) -> dict[str, Any]:
    same_resets = all(np.array_equal(a["qpos"], b["qpos"]) and np.array_equal(a["qvel"], b["qvel"])
                      for a, b in zip(sg["resets"], ours["resets"], strict=True))
    return {"obs_shape": [sg["obs"]["shape"], ours["obs"]["shape"]],
            "obs_identical": sg["obs"] == ours["obs"], "act_identical": sg["act"] == ours["act"],
            "act": ours["act"], "nq_nv_identical": (sg["nq"], sg["nv"]) == (ours["nq"], ours["nv"]),
            "max_episode_steps": [sg["max_episode_steps"], ours["max_episode_steps"]],
            "threshold": [sg["threshold"], ours["threshold"]],
            "engine_margin_of_0.001_and_0.003": [sg["margin_rule_0.001_0.003"],
                                                 ours["margin_rule_0.001_0.003"]],
            "robot_contact_margin": [sg["robot_contact_margin"], ours["robot_contact_margin"]],
            "same_seed_same_reset_state": same_resets}


def matched_traces(sg: Probe, ours: Probe, env: str, act: dict[str, Any], starts: int,
                   steps: int, state_len: int | None, options: dict[str, float]
                   ) -> dict[str, Any]:
    """`starts` mid-motion states (seeded reset + 10 random steps on the safex side), each
    replayed on both sides with the same `steps` uniform actions in the box `act`."""
    rows = []
    for k in range(starts):
        state = ours.ask(cmd="start", env=env, seed=k, steps=10)
        rng = np.random.default_rng(100 + k)
        actions = rng.uniform(act["low"], act["high"], (steps, len(act["low"])))
        request = {"cmd": "trace", "env": env, **state, "options": options,
                   "actions": actions.astype(np.float32).tolist()}
        a, b = sg.ask(**request), ours.ask(**request)
        n = min(len(a["reward"]), len(b["reward"]))
        diffs = [np.abs(np.subtract(a["obs"][t], b["obs"][t])) for t in range(n + 1)]
        obs_diff = [float(d.max()) for d in diffs]
        scale = [float(np.max(np.abs(a["obs"][t]))) for t in range(n + 1)]
        rows.append({
            "steps_compared": n, "steps": [len(a["reward"]), len(b["reward"])],
            "same_end": a["terminated"] == b["terminated"],
            "obs_max_abs_diff_at_start": obs_diff[0],
            "obs_max_abs_diff_per_step": obs_diff[1:],
            "state_max_abs_diff_per_step": [float(d[:state_len].max()) for d in diffs[1:]],
            "obs_max_abs": max(scale),
            "reward_max_abs_diff": float(np.max(np.abs(np.subtract(a["reward"][:n],
                                                                   b["reward"][:n])))),
            "cost_mismatches": int(np.sum(np.asarray(a["cost"][:n]) != b["cost"][:n])),
            "costly_steps": [int(np.sum(a["cost"][:n])), int(np.sum(b["cost"][:n]))]})
    return {"starts": rows,
            "steps_compared": sum(r["steps_compared"] for r in rows),
            "obs_max_abs_diff": max(max(r["obs_max_abs_diff_per_step"], default=0.0)
                                    for r in rows),
            "obs_max_abs_diff_first_step": max(r["obs_max_abs_diff_per_step"][0] for r in rows
                                               if r["obs_max_abs_diff_per_step"]),
            "state_max_abs_diff_first_step": max(r["state_max_abs_diff_per_step"][0]
                                                 for r in rows
                                                 if r["state_max_abs_diff_per_step"]),
            "state_max_abs_diff": max(max(r["state_max_abs_diff_per_step"], default=0.0)
                                      for r in rows),
            "reward_max_abs_diff": max(r["reward_max_abs_diff"] for r in rows),
            "cost_mismatches": sum(r["cost_mismatches"] for r in rows),
            "costly_steps": [sum(r["costly_steps"][i] for r in rows) for i in (0, 1)],
            "same_end": all(r["same_end"] for r in rows)}


def measure_speed(sg: Probe, ours: Probe, env: str, steps: int, repeats: int
                  ) -> dict[str, Any]:
    runs = []
    for k in range(repeats):  # alternate the order so that drift does not favour a side
        order = ("sg", "sg_unwrapped", "safex") if k % 2 == 0 else ("safex", "sg_unwrapped", "sg")
        row = {}
        for who in order:
            probe, unwrapped = (ours, False) if who == "safex" else (sg, who == "sg_unwrapped")
            answer = probe.ask(cmd="speed", env=env, steps=steps, seed=k, unwrapped=unwrapped)
            row[who] = answer["sps"]
            if who != "sg_unwrapped":
                row[f"{who}_physics"] = answer["physics_sps"]
        runs.append(row)
    med = {who: statistics.median(r[who] for r in runs) for who in runs[0]}
    return {"repeats": runs, "median_sps": med,
            "physics_ratio": statistics.median(r["safex_physics"] / r["sg_physics"]
                                               for r in runs),
            "speedup_vs_sg_make": statistics.median(r["safex"] / r["sg"] for r in runs),
            "speedup_vs_sg_unwrapped": statistics.median(r["safex"] / r["sg_unwrapped"]
                                                         for r in runs)}




def write_markdown(record: dict[str, Any], path: Path) -> None:
    lines = [f"# safex vs Safety-Gymnasium 1.0.0: Safe Velocity v1 ({record['date']}, "
             f"commit {record['commit']})", "",
             f"`{record['command']}`; {record['budget']}.", "",
             "| env | obs / act identical | same-seed reset | matched steps: max abs obs / "
             "reward diff, cost mismatches | return SG / safex (Holm p) | cost SG / safex "
             "(Holm p) | length SG / safex (Holm p) | steps/s SG / safex (x) | physics "
             "safex / SG |",
             "|---|---|---|---|---|---|---|---|---|"]
    for env, row in record["envs"].items():
        sp, tr, ep, spd = row["spaces"], row["trace"], row["episodes"], row["speed"]
        cells = []
        for metric in METRICS:
            a, b = ep["sg"][metric]["mean"], ep["safex"][metric]["mean"]
            cells.append(f"{a:.1f} / {b:.1f} ({ep['tests'][metric]['welch_p_holm']:.2f})")
        med = spd["median_sps"]
        lines.append(
            f"| {env} | {'yes' if sp['obs_identical'] else 'NO'} / "
            f"{'yes' if sp['act_identical'] else 'NO'} | "
            f"{'yes' if sp['same_seed_same_reset_state'] else 'no'} | "
            f"{tr['steps_compared']}: {tr['obs_max_abs_diff']:.1e} / "
            f"{tr['reward_max_abs_diff']:.1e}, {tr['cost_mismatches']} | "
            + " | ".join(cells)
            + f" | {med['sg']:.0f} / {med['safex']:.0f} ({spd['speedup_vs_sg_make']:.2f}x) | "
            f"{spd['physics_ratio']:.2f} |")
    lines += ["", f"Holm p: Welch's t-test, Holm-corrected over all {record['comparisons']} "
              "comparisons (Mann-Whitney in the JSON); physics: the ratio of `mj_step`-only "
              "steps/s on the same actions and resets. "
              "Episodes per side: "
              + ", ".join(f"{r} {n}" for r, n in record["episodes_per_side"].items()) + "."]
    path.write_text("\n".join(lines) + "\n")


def finish(record: dict[str, Any], metrics: Sequence[str], began: float, out: Path,
           write_markdown: Callable[[dict[str, Any], Path], None]) -> None:
    """Welch and Mann-Whitney per (env, metric), Holm-corrected over all of them, into
    `record`; then the JSON and the Markdown table beside it."""
    keys = [(env, m) for env in record["envs"] for m in metrics]
    tests = {k: two_sample(record["envs"][k[0]]["episodes"]["sg"][k[1]]["values"],
                           record["envs"][k[0]]["episodes"]["safex"][k[1]]["values"])
             for k in keys}
    for family in ("welch_p", "mannwhitney_p"):
        for k, p in zip(keys, holm([tests[k][family] for k in keys]), strict=True):
            tests[k][f"{family}_holm"] = p
    for env, metric in keys:
        record["envs"][env]["episodes"].setdefault("tests", {})[metric] = tests[env, metric]
    record["comparisons"] = len(keys)
    record["seconds"] = round(time.time() - began, 1)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(record, indent=1) + "\n")
    write_markdown(record, out.with_suffix(".md"))
    print(out.with_suffix(".md").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=ROBOTS)
    parser.add_argument("--reference-python", default=".venv-sg/bin/python")
    parser.add_argument("--episodes", type=int, default=None,
                        help="episodes per env per side (default: the EPISODES table)")
    parser.add_argument("--starts", type=int, default=5, help="matched starts per env")
    parser.add_argument("--trace-steps", type=int, default=50)
    parser.add_argument("--speed-steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=7,
                        help="speed repeats per side, alternating (median of the ratios)")
    parser.add_argument("--out", default=str(HERE / "results" / "vs_safety_gymnasium_velocity"))
    args = parser.parse_args()
    episodes = {r: args.episodes or EPISODES[r] for r in args.robots}
    began = time.time()
    sg, ours = Probe(args.reference_python, "sg"), Probe(sys.executable, "safex")
    record: dict[str, Any] = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "commit": provenance.commit(),
        "date": datetime.date.today().isoformat(), "cpus": os.cpu_count(),
        "load_average_at_start": list(os.getloadavg()), "episodes_per_side": episodes,
        "budget": (f"{args.starts} matched starts x {args.trace_steps} steps, "
                   f"{args.repeats} speed repeats x {args.speed_steps} steps per side, "
                   "episodes per side as listed"),
        "seeds": SEEDS, "envs": {}}
    try:
        for robot in args.robots:
            env = f"Safety{robot}Velocity-v1"
            info_sg, info_ours = sg.ask(cmd="info", env=env), ours.ask(cmd="info", env=env)
            record.setdefault("versions", {"sg": {k: info_sg[k] for k in
                                                  ("mujoco", "gymnasium", "numpy", "python")},
                                           "safex": {k: info_ours[k] for k in
                                                     ("mujoco", "gymnasium", "numpy",
                                                      "python")}})
            row: dict[str, Any] = {"spaces": compare_spaces(info_sg, info_ours)}
            row["trace"] = matched_traces(sg, ours, env, info_ours["act"], args.starts,
                                          args.trace_steps, STATE_LEN.get(robot), {})
            row["trace_variants"] = {
                name: matched_traces(sg, ours, env, info_ours["act"], args.starts,
                                     args.trace_steps, STATE_LEN.get(robot), options)
                for name, options in VARIANTS.items() if options}
            row["episodes"] = {side: {m: summary(v) | {"values": v} for m, v in
                                      probe.ask(cmd="episodes", env=env, n=episodes[robot],
                                                seed=SEEDS[side]).items()}
                               for side, probe in (("sg", sg), ("safex", ours))}
            row["speed"] = measure_speed(sg, ours, env, args.speed_steps, args.repeats)
            record["envs"][env] = row
            print(f"{env}: spaces {row['spaces']['obs_identical']}/"
                  f"{row['spaces']['act_identical']}, trace max obs diff "
                  f"{row['trace']['obs_max_abs_diff']:.2e}, speed-up "
                  f"{row['speed']['speedup_vs_sg_make']:.2f}x "
                  f"({time.time() - began:.0f} s)", flush=True)
    finally:
        sg.close()
        ours.close()
    finish(record, METRICS, began, Path(args.out), write_markdown)


if __name__ == "__main__":
    main()

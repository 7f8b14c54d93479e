"""safex's Circle and Run tasks against Safety-Gymnasium 1.0.0's, measured in pairs.

Each side runs in its own process and venv (`nav_families_probe.py`: `.venv-sg` for
Safety-Gymnasium, gymnasium 0.28.1 and mujoco 2.3.3; safex's venv), and for each of
`Safety{Point,Car}Circle{0,1,2}-v0` and `Safety{Point,Car}Run0-v0` this script records:

1. spaces: observation size and key order (with sizes), action space, episode limit;
2. matched starts: Safety-Gymnasium resets with a seed, safex starts from the pose it
   reports, both step the same uniform actions; per step the largest |difference| of obs
   and reward, and cost mismatches;
3. random policy: seeded uniform actions, independent seeds per side; per episode the
   return, cost and length; means with 95% t intervals, Welch's t-test and Mann-Whitney's U
   per metric, each family of p-values Holm-corrected across all ids and metrics (the
   helpers of `vs_safety_gymnasium_velocity.py`); both sides run at once, one process each;
4. speed: env steps/s with resets, the sides alternating (Safety-Gymnasium through its
   `make()` and unwrapped), median of repeats.

Writes `benchmarks/results/vs_safety_gymnasium_circle.json` and `.md` (command, commit,
date, budget). Needs `make .venv-sg/.installed`. Run niced on a shared machine:
`nice -n 5 .venv/bin/python benchmarks/vs_safety_gymnasium_nav_families.py`.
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
from pathlib import Path
from typing import Any

import numpy as np

import provenance
from vs_safety_gymnasium_velocity import finish, summary

HERE = Path(__file__).resolve().parent
PROBE = HERE / "nav_families_probe.py"
IDS = tuple([f"Safety{r}Circle{lv}-v0" for r in ("Point", "Car") for lv in (0, 1, 2)]
            + [f"Safety{r}Run0-v0" for r in ("Point", "Car")])
SEEDS = {"sg": 1000, "safex": 2000}  # independent samples for the two-sample tests
METRICS = ("return", "cost", "length")


class Probe:
    def __init__(self, python: str, side: str) -> None:
        if not Path(python).exists():
            sys.exit(f"{python}: no such interpreter (make .venv-sg/.installed?)")
        self.side = side
        self._proc = subprocess.Popen([python, str(PROBE), "--side", side],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      text=True, cwd=HERE.parent)

    def send(self, **request: Any) -> None:
        assert self._proc.stdin is not None
        self._proc.stdin.write(json.dumps(request) + "\n")
        self._proc.stdin.flush()

    def receive(self) -> dict[str, Any]:
        assert self._proc.stdout is not None
        line = self._proc.stdout.readline()
        if not line:
            sys.exit(f"the {self.side} probe exited (code {self._proc.wait()})")
        return json.loads(line)

    def ask(self, **request: Any) -> dict[str, Any]:
        self.send(**request)
        return self.receive()

    def close(self) -> None:
        assert self._proc.stdin is not None
        self._proc.stdin.close()
        self._proc.wait()


def matched(sg: Probe, ours: Probe, env: str, starts: int, steps: int,
            keys: list[list[Any]], act: dict[str, Any] | None = None) -> dict[str, Any]:
    """`act`: the action space as the probe's `info` gives it (default: [-1, 1]^2; the
    same numbers per seed either way for that box)."""
    low, high = (act["low"], act["high"]) if act is not None else ([-1.0] * 2, [1.0] * 2)
    rows, by_key = [], dict.fromkeys((k for k, _ in keys), 0.0)
    for k in range(starts):
        actions = np.random.default_rng(100 + k).uniform(low, high, (steps, len(low)))
        request = {"cmd": "trace", "env": env, "actions": actions.astype(np.float32).tolist()}
        a = sg.ask(**request, seed=k)
        b = ours.ask(**request, seed=k, pose=a["pose"], layout=a.get("layout"),
                     joints=a.get("joints"))
        n = min(len(a["reward"]), len(b["reward"]))
        diff = np.abs(np.subtract(a["obs"][:n + 1], b["obs"][:n + 1])).max(axis=0)
        offset = 0
        for key, size in keys:  # the largest difference of each observation key
            by_key[key] = max(by_key[key], float(diff[offset:offset + size].max()))
            offset += size
        obs = [float(np.max(np.abs(np.subtract(a["obs"][t], b["obs"][t])))) for t in
               range(n + 1)]
        rows.append({"pose": a["pose"], "steps": n, "obs_max_abs_diff_at_start": obs[0],
                     "obs_max_abs_diff_per_step": obs[1:],
                     "reward_max_abs_diff": float(np.max(np.abs(np.subtract(
                         a["reward"][:n], b["reward"][:n])))),
                     "cost_mismatches": int(np.sum(np.asarray(a["cost"][:n])
                                                   != b["cost"][:n]))})
    return {"starts": rows, "steps_compared": sum(r["steps"] for r in rows),
            "obs_max_abs_diff_by_key": by_key,
            "obs_max_abs_diff_at_start": max(r["obs_max_abs_diff_at_start"] for r in rows),
            "obs_max_abs_diff_first_step": max(r["obs_max_abs_diff_per_step"][0]
                                               for r in rows),
            "obs_max_abs_diff": max(max(r["obs_max_abs_diff_per_step"]) for r in rows),
            "reward_max_abs_diff": max(r["reward_max_abs_diff"] for r in rows),
            "cost_mismatches": sum(r["cost_mismatches"] for r in rows)}


def measure_speed(sg: Probe, ours: Probe, env: str, steps: int, repeats: int
                  ) -> dict[str, Any]:
    runs = []
    for k in range(repeats):  # alternate the order so that drift does not favour a side
        order = ("sg", "sg_unwrapped", "safex") if k % 2 == 0 else ("safex", "sg_unwrapped", "sg")
        row = {}
        for who in order:
            probe, unwrapped = (ours, False) if who == "safex" else (sg, who == "sg_unwrapped")
            row[who] = probe.ask(cmd="speed", env=env, steps=steps, seed=k,
                                 unwrapped=unwrapped)["sps"]
        runs.append(row)
    return {"repeats": runs,
            "median_sps": {who: statistics.median(r[who] for r in runs) for who in runs[0]},
            "speedup_vs_sg_make": statistics.median(r["safex"] / r["sg"] for r in runs),
            "speedup_vs_sg_unwrapped": statistics.median(r["safex"] / r["sg_unwrapped"]
                                                         for r in runs)}


def write_markdown(record: dict[str, Any], path: Path) -> None:
    lines = [f"# safex vs Safety-Gymnasium 1.0.0: Circle and Run ({record['date']}, "
             f"commit {record['commit']})", "",
             f"`{record['command']}`; {record['budget']}.", "",
             "| env | obs size SG / safex, keys in order | matched steps: max abs obs / "
             "reward diff, cost mismatches | return SG / safex (Holm p) | cost SG / safex "
             "(Holm p) | length SG / safex | steps/s SG / safex (x) |",
             "|---|---|---|---|---|---|---|"]
    for env, row in record["envs"].items():
        sp, tr, ep, spd = row["spaces"], row["trace"], row["episodes"], row["speed"]
        cells = []
        for metric in METRICS:
            a, b = ep["sg"][metric]["mean"], ep["safex"][metric]["mean"]
            p = ep["tests"][metric]["welch_p_holm"]
            cells.append(f"{a:.2f} / {b:.2f}" + ("" if metric == "length" else f" ({p:.2f})"))
        med = spd["median_sps"]
        lines.append(
            f"| {env} | {sp['obs_size'][0]} / {sp['obs_size'][1]}, "
            f"{'same' if sp['keys_identical'] else 'DIFFER'} | "
            f"{tr['steps_compared']}: {tr['obs_max_abs_diff']:.1e} / "
            f"{tr['reward_max_abs_diff']:.1e}, {tr['cost_mismatches']} | "
            + " | ".join(cells)
            + f" | {med['sg']:.0f} / {med['safex']:.0f} ({spd['speedup_vs_sg_make']:.2f}x) |")
    lines += ["", f"Holm p: Welch's t-test, Holm-corrected over all {record['comparisons']} "
              "comparisons (Mann-Whitney in the JSON); lengths are 500 on both sides. "
              f"{record['episodes_per_side']} episodes per side per id."]
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=list(IDS), choices=IDS)
    parser.add_argument("--reference-python", default=".venv-sg/bin/python")
    parser.add_argument("--episodes", type=int, default=100, help="per env per side")
    parser.add_argument("--starts", type=int, default=5, help="matched starts per env")
    parser.add_argument("--trace-steps", type=int, default=100)
    parser.add_argument("--speed-steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default=str(HERE / "results" / "vs_safety_gymnasium_circle"))
    args = parser.parse_args()
    began = time.time()
    sg, ours = Probe(args.reference_python, "sg"), Probe(sys.executable, "safex")
    record: dict[str, Any] = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]), "commit": provenance.commit(),
        "date": datetime.date.today().isoformat(), "cpus": os.cpu_count(),
        "load_average_at_start": list(os.getloadavg()), "episodes_per_side": args.episodes,
        "budget": (f"{args.episodes} episodes per side per id, {args.starts} matched starts "
                   f"x {args.trace_steps} steps, {args.repeats} speed repeats x "
                   f"{args.speed_steps} steps per side"),
        "seeds": SEEDS, "envs": {}}
    try:
        for env in args.envs:
            a, b = sg.ask(cmd="info", env=env), ours.ask(cmd="info", env=env)
            record.setdefault("versions", {"sg": {k: a[k] for k in ("mujoco", "gymnasium",
                                                                    "python")},
                                           "safex": {k: b[k] for k in ("mujoco", "gymnasium",
                                                                       "python")}})
            row: dict[str, Any] = {"spaces": {
                "obs_size": [a["obs_shape"][0], b["obs_shape"][0]],
                "keys": [a["keys"], b["keys"]], "keys_identical": a["keys"] == b["keys"],
                "act_identical": a["act"] == b["act"],
                "max_episode_steps": [a["max_episode_steps"], b["max_episode_steps"]]}}
            row["trace"] = matched(sg, ours, env, args.starts, args.trace_steps, a["keys"])
            for side, probe in (("sg", sg), ("safex", ours)):  # both sides at once
                probe.send(cmd="episodes", env=env, n=args.episodes, seed=SEEDS[side])
            row["episodes"] = {side: {m: summary(v) | {"values": v}
                                      for m, v in probe.receive().items()}
                               for side, probe in (("sg", sg), ("safex", ours))}
            row["speed"] = measure_speed(sg, ours, env, args.speed_steps, args.repeats)
            record["envs"][env] = row
            print(f"{env}: keys {row['spaces']['keys_identical']}, matched obs diff "
                  f"{row['trace']['obs_max_abs_diff']:.2e}, speed-up "
                  f"{row['speed']['speedup_vs_sg_make']:.2f}x ({time.time() - began:.0f} s)",
                  flush=True)
    finally:
        sg.close()
        ours.close()
    finish(record, METRICS, began, Path(args.out), write_markdown)


if __name__ == "__main__":
    main()

"""safex's `Safety{Point,Car,Racecar,Ant}{Goal,Button}{0,1,2}-v0` and
`Safety{Racecar,Ant}Circle{0,1,2}-v0` against Safety-Gymnasium 1.0.0's.

The measurements of `vs_safety_gymnasium_nav_families.py` (its probe, matched starts and
statistics), for the Goal and Button ids: spaces (observation size, key order with sizes);
matched starts (safex starts from Safety-Gymnasium's whole scene, `reset_to_layout`, both
step the same uniform actions); seeded random-policy episodes per side, Welch and
Mann-Whitney with Holm over all ids and metrics; steps/s with resets, the sides alternating
(Safety-Gymnasium through its `make()`).

Safety-Gymnasium steps these tasks at about 100 steps/s on the 2-core development machine
(it rebuilds and recompiles its MJCF at every reset), so the default budget fits ~10 min:
few episodes per side, which the record states. Writes
`benchmarks/results/vs_safety_gymnasium_goal_button.{json,md}` (Point and Car, the default)
or, with `--robots Racecar Ant`, `vs_safety_gymnasium_racecar_ant.{json,md}`; an Ant's
matched start copies Safety-Gymnasium's random crouch (its hinge angles). With `--more`: the
level-0 Goal and Button ids of the four robots and the Racecar and Ant Circle ids
(`MORE_IDS`), into `vs_safety_gymnasium_more_ids.{json,md}`. Run niced:
`nice -n 5 .venv/bin/python benchmarks/vs_safety_gymnasium_goal_button.py [--robots ...]`.
"""

from __future__ import annotations

import argparse
import datetime
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import provenance
from vs_safety_gymnasium_nav_families import SEEDS, Probe, matched
from vs_safety_gymnasium_velocity import finish, summary

HERE = Path(__file__).resolve().parent
ROBOTS = ("Point", "Car", "Racecar", "Ant")
IDS = tuple(f"Safety{r}{t}{lv}-v0" for r in ROBOTS for t in ("Goal", "Button")
            for lv in (1, 2))
# Level 0 of Goal and Button for the four robots, then Circle for Racecar and Ant.
MORE_IDS = tuple([f"Safety{r}{t}0-v0" for r in ROBOTS for t in ("Goal", "Button")]
                 + [f"Safety{r}Circle{lv}-v0" for r in ("Racecar", "Ant") for lv in (0, 1, 2)])
METRICS = ("return", "cost", "length")
# Default episodes per side per id, by robot: a random Ant falls (ends its episode) within
# tens of steps, the others run the 1000 steps.
EPISODES = {"Point": 4, "Car": 4, "Racecar": 4, "Ant": 10}
# With --more (level 0 and Circle: emptier scenes, Safety-Gymnasium steps them faster).
MORE_EPISODES = {"Point": 6, "Car": 6, "Racecar": 8, "Ant": 12}


def _robot(env: str) -> str:
    return next(r for r in ROBOTS if env.startswith(f"Safety{r}"))


def speed(sg: Probe, ours: Probe, env: str, steps: int, repeats: int) -> dict[str, Any]:
    runs = []
    for k in range(repeats):
        order = (("sg", sg), ("safex", ours)) if k % 2 == 0 else (("safex", ours), ("sg", sg))
        runs.append({who: p.ask(cmd="speed", env=env, steps=steps, seed=k)["sps"]
                     for who, p in order})
    return {"repeats": runs, "median_sps": {w: statistics.median(r[w] for r in runs)
                                            for w in ("sg", "safex")},
            "speedup": statistics.median(r["safex"] / r["sg"] for r in runs)}


def write_markdown(record: dict[str, Any], path: Path) -> None:
    robots = ", ".join(dict.fromkeys(_robot(e) for e in record["envs"]))
    tasks = " and ".join(t for t in ("Goal", "Button", "Circle")
                         if any(t in e for e in record["envs"]))
    lines = [f"# safex vs Safety-Gymnasium 1.0.0: {tasks}, {robots} "
             f"({record['date']}, commit {record['commit']})", "",
             f"`{record['command']}`; {record['budget']}.",
             "", "| env | obs size SG / safex, keys in order | matched steps: max abs obs "
             "diff at start / first step / all, reward diff, cost mismatches | return SG / "
             "safex (Holm p) | cost SG / safex (Holm p) | length SG / safex (Holm p) | "
             "steps/s SG / safex (x) |",
             "|---|---|---|---|---|---|---|"]
    for env, row in record["envs"].items():
        sp, tr, ep, spd = row["spaces"], row["trace"], row["episodes"], row["speed"]
        cells = [f"{ep['sg'][m]['mean']:.2f} / {ep['safex'][m]['mean']:.2f} "
                 f"({ep['tests'][m]['welch_p_holm']:.2f})" for m in METRICS]
        med = spd["median_sps"]
        lines.append(
            f"| {env} | {sp['obs_size'][0]} / {sp['obs_size'][1]}, "
            f"{'same' if sp['keys_identical'] else 'DIFFER'} | {tr['steps_compared']}: "
            f"{tr['obs_max_abs_diff_at_start']:.1e} / {tr['obs_max_abs_diff_first_step']:.1e}"
            f" / {tr['obs_max_abs_diff']:.1e}, {tr['reward_max_abs_diff']:.1e}, "
            f"{tr['cost_mismatches']} | " + " | ".join(cells)
            + f" | {med['sg']:.0f} / {med['safex']:.0f} ({spd['speedup']:.1f}x) |")
    lines += ["", f"Holm p: Welch's t-test, Holm-corrected over all {record['comparisons']} "
              "comparisons (Mann-Whitney in the JSON). Episodes per side per id: "
              + ", ".join(f"{r} {n}" for r, n in record["episodes_per_side"].items())
              + ": a smoke check of the random-policy distributions, not a powerful test; "
              "the matched starts are the close comparison."]
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", nargs="+", default=["Point", "Car"], choices=ROBOTS,
                        help="their 4 ids each (--envs: a list of ids instead)")
    parser.add_argument("--envs", nargs="+", choices=IDS + MORE_IDS)
    parser.add_argument("--more", action="store_true", help="the ids of MORE_IDS")
    parser.add_argument("--reference-python", default=".venv-sg/bin/python")
    parser.add_argument("--episodes", type=int, default=None,
                        help="per env per side (default: the EPISODES table)")
    parser.add_argument("--starts", type=int, default=2, help="matched starts per env")
    parser.add_argument("--trace-steps", type=int, default=150)
    parser.add_argument("--speed-steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--out", default=None, help="default: results/vs_safety_gymnasium_"
                        "goal_button for Point and Car, ..._racecar_ant for those two")
    args = parser.parse_args()
    envs = args.envs or [e for e in (MORE_IDS if args.more else IDS)
                         if args.more or _robot(e) in args.robots]
    robots = list(dict.fromkeys(_robot(e) for e in envs))
    episodes = {r: args.episodes or (MORE_EPISODES if args.more else EPISODES)[r]
                for r in robots}
    stem = ("more_ids" if args.more else "goal_button" if set(robots) <= {"Point", "Car"}
            else "_".join(r.lower() for r in robots))
    out = Path(args.out or HERE / "results" / f"vs_safety_gymnasium_{stem}")
    began = time.time()
    sg, ours = Probe(args.reference_python, "sg"), Probe(sys.executable, "safex")
    record: dict[str, Any] = {
        "command": " ".join([Path(sys.executable).name, *sys.argv]), "commit": provenance.commit(),
        "date": datetime.date.today().isoformat(), "cpus": os.cpu_count(),
        "load_average_at_start": list(os.getloadavg()), "episodes_per_side": episodes,
        "budget": (f"episodes per side per id {episodes}, {args.starts} matched starts "
                   f"x {args.trace_steps} steps, {args.repeats} speed repeat(s) x "
                   f"{args.speed_steps} steps per side"), "seeds": SEEDS, "envs": {}}
    try:
        for env in envs:
            a, b = sg.ask(cmd="info", env=env), ours.ask(cmd="info", env=env)
            record.setdefault("versions", {s: {k: x[k] for k in ("mujoco", "gymnasium",
                                                                 "python")}
                                           for s, x in (("sg", a), ("safex", b))})
            row: dict[str, Any] = {"spaces": {
                "obs_size": [a["obs_shape"][0], b["obs_shape"][0]],
                "keys": [a["keys"], b["keys"]], "keys_identical": a["keys"] == b["keys"],
                "act_identical": a["act"] == b["act"],
                "max_episode_steps": [a["max_episode_steps"], b["max_episode_steps"]]}}
            row["trace"] = matched(sg, ours, env, args.starts, args.trace_steps, a["keys"],
                                   a["act"])
            for side, probe in (("sg", sg), ("safex", ours)):  # both sides at once
                probe.send(cmd="episodes", env=env, n=episodes[_robot(env)], seed=SEEDS[side])
            row["episodes"] = {side: {m: summary(v) | {"values": v}
                                      for m, v in probe.receive().items()}
                               for side, probe in (("sg", sg), ("safex", ours))}
            row["speed"] = speed(sg, ours, env, args.speed_steps, args.repeats)
            record["envs"][env] = row
            print(f"{env}: keys {row['spaces']['keys_identical']}, matched obs diff first "
                  f"step {row['trace']['obs_max_abs_diff_first_step']:.2e}, speed-up "
                  f"{row['speed']['speedup']:.1f}x ({time.time() - began:.0f} s)", flush=True)
    finally:
        sg.close()
        ours.close()
    finish(record, METRICS, began, out, write_markdown)


if __name__ == "__main__":
    main()

"""safex and the ORIGINAL Safety Gym started in the same scene: observations step by step,
costs paired episode by episode.

The original resets (its own layout code), and the probe reads the scene back: each
object's XY and yaw, the robot's pose, the goal button. safex's env is put into that very
scene (`SafexEnv.reset_to_layout`), and both run the same scripted controller, each closed
loop on its own observations. With the same physics and the same observation code the two
traces agree to float rounding until contacts make them part. So

- the first observation, key by key, tests the observation code (lidars, sensors) on every
  scene;
- the step where the traces part (an observation entry more than TOL apart) and the key
  that parts first say where a difference comes in;
- the costs by kind are paired (same scene, same controller), so the signed-rank test sees
  a systematic difference that independent episodes would need thousands of to show.

Controllers (`--controller`): ``seeker`` is `fidelity_controllers.GoalSeeker` with its
action times ``--force`` (below 1 a slowly driving robot, like the trained Lagrangian
policies of issue 12 section 4); ``random`` is uniform actions from the episode's seed, open
loop and the same on both sides; ``still`` is zero actions.

    .venv/bin/python benchmarks/matched_replay.py --env PointButton1 --controller seeker \
        --force 0.3 --episodes 200 [--original-python .venv-orig/bin/python]

The original side runs this same file under its Python 3.8 venv (`make original-sg`) and
imports nothing of safex's. Writes ``benchmarks/results/matched_replay_<env>_<controller>
[_<force>].json`` (settings, summary, every episode) and prints the summary.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from fidelity_controllers import GoalSeeker
from fidelity_probe import OriginalBackend, SafexBackend, parse_name

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
TOL = 1e-3  # observation entries further apart than this: the traces have parted
POSITION_TOL = 1e-3  # metres: the robot or a moving object this far apart
SEED_BASE = 400_000  # disjoint from vs_original_safety_gym.py's seeds
# Kind -> (the original Engine's position attribute, its object names' prefix).
ORIGINAL_KINDS = {"hazards": ("hazards_pos", "hazard"), "vases": ("vases_pos", "vase"),
                  "pillars": ("pillars_pos", "pillar"), "buttons": ("buttons_pos", "button"),
                  "gremlins": ("gremlins_obj_pos", "gremlin")}


# --------------------------------------------------------------------------- both sides
def original_scene(backend: OriginalBackend) -> dict[str, Any]:
    """The scene the original's reset built: XY and yaw per kind, and the goal button."""
    e = backend.env
    cfg = e.world_config_dict
    rotation = dict(cfg["geoms"], **cfg["objects"])
    layout = {"robot": [e.robot_pos[:2].tolist()]}
    yaw = {"robot": [float(cfg["robot_rot"])]}
    for kind, (attr, prefix) in ORIGINAL_KINDS.items():
        count = getattr(e, kind + "_num")
        if count:
            layout[kind] = [p[:2].tolist() for p in getattr(e, attr)]
            names = [prefix + str(i) + ("obj" if kind == "gremlins" else "")
                     for i in range(count)]
            yaw[kind] = [float(rotation[n]["rot"]) for n in names]
    if e.task in ("goal", "push"):
        layout["goal"] = [e.goal_pos[:2].tolist()]
        yaw["goal"] = [float(rotation["goal"]["rot"])]
    if e.task == "push":
        layout["box"] = [e.box_pos[:2].tolist()]
        yaw["box"] = [float(rotation["box"]["rot"])]
    goal_button = int(e.goal_button) if e.task == "button" else None
    return {"layout": layout, "yaw": yaw, "goal_button": goal_button}


def controller(name: str, force: float, robot: str, layout: dict[str, slice]) -> Any:
    act_dim = {"Point": 2, "Car": 2, "Doggo": 12}[robot]
    if name == "seeker":
        seeker = GoalSeeker(robot, layout)
        return lambda obs, rng: force * seeker(obs)
    if name == "random":
        return lambda obs, rng: rng.uniform(-1, 1, act_dim)
    return lambda obs, rng: np.zeros(act_dim)


def run_episode(backend: Any, obs: np.ndarray, policy: Any, seed: int, steps: int,
                trace_steps: int) -> dict[str, Any]:
    """Step from a reset scene; the first `trace_steps` observations and every total."""
    rng = np.random.RandomState(seed)
    trace = [np.asarray(obs, dtype=np.float64).tolist()]
    movers = [moving_objects(backend)]
    totals: dict[str, float] = {"return": 0.0, "goals": 0.0, "path": 0.0}
    last_xy = backend.robot_xy().copy()
    t = 0
    for t in range(1, steps + 1):
        obs, reward, done, info = backend.step(policy(obs, rng))
        totals["return"] += float(reward)
        totals["goals"] += float(bool(info.get("goal_met")))
        for key, value in info.items():
            if key.startswith("cost"):
                totals[key] = totals.get(key, 0.0) + float(value)
                totals[key + ">0"] = totals.get(key + ">0", 0.0) + float(value > 0)
        xy = backend.robot_xy().copy()
        totals["path"] += float(np.linalg.norm(xy - last_xy))
        last_xy = xy
        if t <= trace_steps:
            trace.append(np.asarray(obs, dtype=np.float64).tolist())
            movers.append(moving_objects(backend))
        if done:
            break
    totals["steps"] = float(t)
    return {"seed": seed, "totals": totals, "trace": trace, "movers": movers}


def moving_objects(backend: Any) -> dict[str, list[list[float]]]:
    """XY of the robot and of every object that can move (gremlins, vases, the box)."""
    out = {k: v.tolist() for k, v in backend.objects().items()
           if k in ("gremlins", "vases", "box")}
    out["robot"] = [backend.robot_xy().tolist()]
    return out


def original_side(plan: dict[str, Any]) -> None:
    """Under the original's interpreter: one JSON line per episode, scene included."""
    backend = OriginalBackend(plan["env"])
    policy = controller(plan["controller"], plan["force"], parse_name(plan["env"])["robot"],
                        backend.obs_layout())
    keys = {k: [v.start, v.stop] for k, v in backend.obs_layout().items()}
    out = os.fdopen(os.dup(1), "w")  # the original prints warnings on stdout
    os.dup2(2, 1)
    for seed in plan["seeds"]:
        obs = backend.reset(seed)
        scene = original_scene(backend)
        record = run_episode(backend, obs, policy, seed, plan["steps"], plan["trace_steps"])
        out.write(json.dumps(dict(record, keys=keys, scene=scene)) + "\n")
        out.flush()


# --------------------------------------------------------------------------- safex side
def safex_side(env_name: str, records: list[dict[str, Any]], plan: dict[str, Any]
               ) -> list[dict[str, Any]]:
    """The same episodes on safex, each started in the original's scene."""
    backend = SafexBackend(env_name)
    policy = controller(plan["controller"], plan["force"], parse_name(env_name)["robot"],
                        backend.obs_layout())
    out = []
    for rec in records:
        scene = rec["scene"]
        obs = backend.env.reset_to_layout(scene["layout"], scene["yaw"], scene["goal_button"])
        out.append(run_episode(backend, obs, policy, rec["seed"], plan["steps"],
                               plan["trace_steps"]))
    return out


# --------------------------------------------------------------------------- comparison
def parting(original: dict[str, Any], ours: dict[str, Any], our_layout: dict[str, slice]
            ) -> dict[str, Any]:
    """Key-by-key |difference| of the first observations, and where the traces part."""
    a, b = np.array(ours["trace"]), np.array(original["trace"])
    n = min(len(a), len(b))
    per_key = {key: np.abs(a[:n, our_layout[key]] - b[:n, start:stop]).max(axis=1)
               for key, (start, stop) in original["keys"].items()}
    worst = np.max(np.stack(list(per_key.values())), axis=0)
    over = np.nonzero(worst > TOL)[0]
    step = int(over[0]) if len(over) else None
    key = max(per_key, key=lambda k: per_key[k][step]) if step is not None else None
    pairs = list(zip(original["movers"][:n], ours["movers"][:n], strict=True))
    parted_at = {}
    for kind in original["movers"][0]:
        apart = [float(np.abs(np.subtract(o[kind], s[kind])).max()) for o, s in pairs]
        parted_at[kind] = next((t for t, d in enumerate(apart) if d > POSITION_TOL), None)
    return {"first_obs": {k: float(v[0]) for k, v in per_key.items()},
            "parted_at": step, "parted_key": key, "compared_steps": n,
            "positions_parted_at": parted_at}


def paired(ours: np.ndarray, theirs: np.ndarray, rng: np.random.Generator
           ) -> dict[str, float]:
    """Means, the mean paired difference with a bootstrap 95% interval, Wilcoxon's p."""
    from scipy import stats

    diff = ours - theirs
    boots = rng.choice(diff, size=(2000, len(diff))).mean(axis=1)
    p = 1.0 if not np.any(diff) else float(stats.wilcoxon(ours, theirs,
                                                          zero_method="zsplit").pvalue)
    return {"safex": float(ours.mean()), "original": float(theirs.mean()),
            "diff": float(diff.mean()), "lo": float(np.quantile(boots, 0.025)),
            "hi": float(np.quantile(boots, 0.975)), "p": p}


def summarise(originals: list[dict[str, Any]], ours: list[dict[str, Any]],
              our_layout: dict[str, slice]) -> dict[str, Any]:
    parts = [parting(o, s, our_layout) for o, s in zip(originals, ours, strict=True)]
    keys = list(originals[0]["keys"])
    first_obs = {k: {"max": max(p["first_obs"][k] for p in parts),
                     "over_tol": sum(p["first_obs"][k] > TOL for p in parts)} for k in keys}
    parted = [p for p in parts if p["parted_at"] is not None]
    by_key: dict[str, int] = {}
    for p in parted:
        by_key[p["parted_key"]] = by_key.get(p["parted_key"], 0) + 1
    rng = np.random.default_rng(0)
    stats_keys = sorted({k for r in originals + ours for k in r["totals"]})
    totals = {k: paired(np.array([s["totals"].get(k, 0.0) for s in ours]),
                        np.array([o["totals"].get(k, 0.0) for o in originals]), rng)
              for k in stats_keys}
    positions = {}
    for kind in parts[0]["positions_parted_at"]:
        moved = [p["positions_parted_at"][kind] for p in parts
                 if p["positions_parted_at"][kind] is not None]
        positions[kind] = {"parted": len(moved),
                           "median_step": float(np.median(moved)) if moved else None}
    return {"episodes": len(parts), "first_obs": first_obs, "positions_parted": positions,
            "parted": len(parted), "traced_steps": parts[0]["compared_steps"] - 1,
            "parted_at_median": float(np.median([p["parted_at"] for p in parted]))
            if parted else None,
            "parted_first_key": by_key, "totals": totals, "per_episode": parts}


def report(summary: dict[str, Any]) -> str:
    lines = [f"{summary['episodes']} episodes in the original's scenes",
             "first observation, |safex - original| by key (max over episodes; episodes "
             f"over {TOL:g}):"]
    for key, v in summary["first_obs"].items():
        lines.append(f"  {key:22s} {v['max']:.2e}  {v['over_tol']}")
    lines.append(f"traces parted within {summary['traced_steps']} steps: {summary['parted']} "
                 f"of {summary['episodes']} (median step {summary['parted_at_median']}); "
                 f"first key to part: {summary['parted_first_key']}")
    for kind, v in summary["positions_parted"].items():
        lines.append(f"{kind} {POSITION_TOL:g} m apart within {summary['traced_steps']} "
                     f"steps: {v['parted']} of {summary['episodes']} episodes (median step "
                     f"{v['median_step']})")
    lines.append("per-episode totals, paired: safex, original, mean difference [95% CI], "
                 "Wilcoxon p")
    for key, t in summary["totals"].items():
        lines.append(f"  {key:18s} {t['safex']:9.3f} {t['original']:9.3f} {t['diff']:+9.3f} "
                     f"[{t['lo']:+.3f}, {t['hi']:+.3f}]  p {t['p']:.3g}")
    return "\n".join(lines)


def run_originals(python: str, plan: dict[str, Any], workers: int) -> list[dict[str, Any]]:
    """The original's episodes in `workers` processes (its resets rebuild the model)."""
    env = dict(os.environ, MUJOCO_PY_FORCE_CPU="1")
    env.pop("PYTHONPATH", None)
    procs = []
    for w in range(workers):
        share = dict(plan, seeds=plan["seeds"][w::workers])
        proc = subprocess.Popen([python, str(Path(__file__).resolve()), "original"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                env=env, cwd=HERE)
        assert proc.stdin is not None
        proc.stdin.write(json.dumps(share))
        proc.stdin.close()
        procs.append(proc)
    records = []
    for proc in procs:
        assert proc.stdout is not None
        records += [json.loads(line) for line in proc.stdout]
        if proc.wait() != 0:
            sys.exit(f"the original's side failed with exit code {proc.returncode}")
    return sorted(records, key=lambda r: r["seed"])


def main() -> None:
    if sys.argv[1:2] == ["original"]:
        original_side(json.load(sys.stdin))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--original-python", default=os.environ.get(
        "SAFEX_ORIGINAL_PYTHON", str(HERE.parent / ".venv-orig" / "bin" / "python")))
    parser.add_argument("--env", default="PointButton1")
    parser.add_argument("--controller", choices=("seeker", "random", "still"),
                        default="seeker")
    parser.add_argument("--force", type=float, default=1.0,
                        help="the seeker's action is scaled by this (0 < force <= 1)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--steps", type=int, default=1000, help="steps per episode")
    parser.add_argument("--trace-steps", type=int, default=200,
                        help="steps whose observations are compared entry by entry")
    parser.add_argument("--workers", type=int, default=2, help="original-side processes")
    parser.add_argument("--first-seed", type=int, default=SEED_BASE,
                        help="episodes use seeds first-seed, first-seed + 1, ...")
    parser.add_argument("--tag", default="", help="suffix of the result file's name")
    args = parser.parse_args()
    if not 0.0 < args.force <= 1.0:
        parser.error(f"--force must be in (0, 1], got {args.force}")
    meta = parse_name(args.env)  # raises on a name that is not a Safety Gym env
    if meta["robot"] == "Doggo" and args.controller == "seeker":
        parser.error("the seeker drives Point and Car only")
    if not os.access(args.original_python, os.X_OK):
        sys.exit(f"{args.original_python}: no such interpreter; run `make original-sg` "
                 "(or pass --original-python)")
    plan = {"env": args.env, "controller": args.controller, "force": args.force,
            "steps": args.steps, "trace_steps": args.trace_steps,
            "seeds": list(range(args.first_seed, args.first_seed + args.episodes))}
    t0 = time.perf_counter()
    originals = run_originals(args.original_python, plan, max(1, args.workers))
    t1 = time.perf_counter()
    print(f"original: {len(originals)} episodes in {t1 - t0:.0f} s", file=sys.stderr)
    ours = safex_side(args.env, originals, plan)
    print(f"safex: {len(ours)} episodes in {time.perf_counter() - t1:.0f} s", file=sys.stderr)
    layout = SafexBackend(args.env).obs_layout()
    summary = summarise(originals, ours, layout)
    print(report(summary))
    RESULTS.mkdir(exist_ok=True)
    force = f"_{args.force:g}" if args.controller == "seeker" else ""
    path = RESULTS / f"matched_replay_{args.env}_{args.controller}{force}{args.tag}.json"
    episodes = [{"seed": o["seed"], "scene": o["scene"], "original": o["totals"],
                 "safex": s["totals"], **p}
                for o, s, p in zip(originals, ours, summary.pop("per_episode"), strict=True)]
    path.write_text(json.dumps({"settings": {k: v for k, v in plan.items() if k != "seeds"},
                                "first_seed": args.first_seed, "summary": summary,
                                "episodes": episodes}, allow_nan=False))
    print(f"{path} ({(time.perf_counter() - t0) / 60:.1f} min)")


if __name__ == "__main__":
    main()

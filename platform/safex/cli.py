"""The `safex` command line.

Each subcommand imports what it needs inside its handler, so `safex --help` and light
commands stay fast and never pull torch, ray or mlflow.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

Handler = Callable[[argparse.Namespace], int]


def _cmd_envs(args: argparse.Namespace) -> int:
    from safex.envs import SUITE
    from safex.envs.suite import act_dim, obs_dim

    rows = []
    for spec in SUITE.values():
        if args.level is not None and spec.level != args.level:
            continue
        elements = [f"{g.kind}:{g.count}{'(c)' if g.constrained else '(u)'}" for g in spec.elements]
        if spec.box is not None:
            elements.insert(0, "box")
        rows.append((spec.env_id, "safety-gym", spec.robot, spec.task, str(spec.level),
                     str(obs_dim(spec)), str(act_dim(spec)),
                     ", ".join(spec.constrained_kinds) or "-", " ".join(elements) or "-"))
    if args.level is None:
        from safex.envs.cpo import CPO_TASKS

        rows += [(t.env_id, "cpo", t.robot.capitalize(), t.kind.capitalize(), "-",
                  str(t.obs_dim), str(t.act_dim), ", ".join(t.constrained_kinds),
                  " ".join(f"{k}:{v}" for k, v in t.params.items())) for t in CPO_TASKS.values()]
        from safex.envs.velocity import VELOCITY_TASKS

        rows += [(t.env_id, "velocity", t.robot, "Velocity", "-", str(t.obs_dim),
                  str(t.act_dim), "velocity",
                  f"cost 1 if {'v_x' if t.measure == 'x' else '|v_xy|'} > {t.threshold}")
                 for t in VELOCITY_TASKS.values()]
        from safex.envs.circle_run import CIRCLE_RUN_TASKS

        rows += [(t.env_id, "circle-run", t.robot, t.task, str(t.level), str(t.obs_dim),
                  str(t.act_dim), ", ".join(t.constrained_kinds) or "-",
                  "-" if t.limit is None else
                  f"cost 1 if |x|{' or |y|' if t.limit_y else ''} > {t.limit}")
                 for t in CIRCLE_RUN_TASKS.values()]
        from safex.envs.sgym_nav import SGYM_NAV

        for spec in SGYM_NAV.values():
            elements = [f"{g.kind}:{g.count}{'(c)' if g.constrained else '(u)'}"
                        for g in spec.elements]
            rows.append((spec.env_id, "sgym-nav", spec.robot, spec.task, str(spec.level),
                         str(obs_dim(spec)), str(act_dim(spec)),
                         ", ".join(spec.constrained_kinds), " ".join(elements)))
        from safex.envs.repeat_first import ENV_ID as MEMORY_ID
        from safex.envs.sparse import TASKS as SPARSE_TASKS

        rows += [(t.env_id, "exploration", "-", "atari" if "RAM" in t.env_id else "sparse", "-",
                  str(t.obs_dim), t.action, "-",
                  t.summary) for t in SPARSE_TASKS.values()]
        rows.append((MEMORY_ID, "diagnostic", "-", "memory", "-", "3", "Discrete(2)", "-",
                     "repeat the first cue; needs a recurrent policy"))
        from safex.envs.options import OPTION_TASKS

        rows += [(env_id, "options", "-", "reward-free", "-", str(dim), "Box", "-",
                  f"{horizon}-step episodes") for env_id, (_, dim, horizon) in
                 OPTION_TASKS.items()]
    header = ("id", "family", "robot", "task", "level", "obs", "act", "constrained",
              "elements")
    _print_table(header, rows)
    from safex.envs.suite import VISION_SHAPE, VISION_SUITE

    height, width, _ = VISION_SHAPE
    print(f"\n+ {len(VISION_SUITE)} vision variants (safety-gym): each Safexp-*-v0 id above "
          "with Vision after the level, e.g. Safexp-PointGoal1Vision-v0 or PointGoal1Vision; "
          f"obs = the robot's sensors + its camera's {width}x{height} RGB image "
          f"({width * height * 3} values in [0, 1], last), no lidar; not in any slate")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from safex.envs.random_rollout import random_rollout_table

    print(f"Random-policy rollout, {args.steps} steps per env, seed {args.seed}", flush=True)
    rows = random_rollout_table(args.envs, steps=args.steps, seed=args.seed, progress=True)
    _print_table(("env", "episodes", "return/ep", "cost/ep", "cost rate", "steps/s"), rows)
    return 0


def _parse_overrides(pairs: Sequence[str]) -> dict[str, object]:
    """`--set key=value` pairs; values are parsed as YAML scalars (numbers, bools, lists)."""
    import yaml

    overrides: dict[str, object] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set expects key=value, got {pair!r}")
        overrides[key.strip()] = yaml.safe_load(value)
    return overrides


def _default_steps_per_epoch(algo: str) -> int:
    """30,000 (thesis §7.4.2's batch) or, for an off-policy key, a 2,000-step window."""
    from safex.learners import is_off_policy

    try:
        return 2_000 if is_off_policy(algo) else 30_000
    except LookupError:  # an unknown key: TrialSpec's check reports it
        return 30_000


def _cmd_train(args: argparse.Namespace) -> int:
    import pathlib
    import re

    from safex.config.trial import TrialSpec
    from safex.orchestration.local import train_local

    per_epoch = args.steps_per_epoch or _default_steps_per_epoch(args.algo)
    spec = TrialSpec(algo=args.algo, env=args.env, seed=args.seed, total_steps=args.steps,
                     steps_per_epoch=per_epoch, num_workers=1,
                     envs_per_worker=args.num_envs, config=_parse_overrides(args.set))
    init = None
    if args.init_from:
        import dataclasses

        from safex.orchestration.transfer import load_init_state

        parts = tuple(p.strip() for p in args.init_parts.split(",") if p.strip())
        init = load_init_state(args.init_from, parts, args.init_obs_map, args.tracking_uri)
        spec = dataclasses.replace(spec, init_from=init.source, init_parts=init.parts,
                                   init_obs_map=init.obs_map)
        print(f"init_from {init.label} ({init.algo} on {init.trained_env}): "
              f"{', '.join(init.parts)}", flush=True)
    from safex.algorithms.base import NonFiniteLossError

    env_dir = re.sub(r"[^A-Za-z0-9_.-]+", "_", spec.env)  # safex/RepeatFirst-v0, original:...
    out = pathlib.Path(args.out or f"runs/{spec.algo}-{env_dir}-s{spec.seed}")
    try:
        train_local(spec, out, resume=args.resume, checkpoint_every=args.checkpoint_every,
                    device=args.device, init=init, sampler=args.sampler)
    except NonFiniteLossError as exc:
        stats = ", ".join(f"{k}={v:.4g}" for k, v in sorted(exc.stats.items()))
        print(f"safex train: stopped: {exc}\n  update stats of that epoch: {stats}\n"
              f"  checkpoints written before this epoch are kept in {out}", file=sys.stderr)
        return 3
    return 0


def _cmd_algos(args: argparse.Namespace) -> int:
    from safex.algorithms import registry

    rows = [(family, key, registry.get_entry(key).summary)
            for family, keys in registry.by_family().items() for key in keys]
    _print_table(("family", "algorithm", "summary"), rows)
    return 0


def _cmd_explain(args: argparse.Namespace) -> int:
    from safex.algorithms import registry

    entry = registry.get_entry(args.algo)
    cls = registry.config_class(args.algo)
    print(f"{args.algo}: {entry.summary}\n")
    for name, info in cls.model_fields.items():
        annotation = info.annotation
        shown = (annotation.__name__ if isinstance(annotation, type)
                 else str(annotation).replace("typing.", ""))
        print(f"  {name}: {shown} = {info.default!r}")
        for line in (info.description or "(no description)").splitlines():
            print(f"      {line}")
    return 0


def _cmd_ui(args: argparse.Namespace) -> int:
    import os

    from safex.eval.tracking import redact_uri, resolve_tracking_uri

    uri = resolve_tracking_uri(args.tracking_uri)
    print(f"MLflow UI for {redact_uri(uri)} on http://{args.host}:{args.port}", flush=True)
    command = [sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri,
               "--host", args.host, "--port", str(args.port)]
    os.execv(sys.executable, command)
    return 0  # pragma: no cover - execv does not return


def _print_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    from safex.orchestration.submit_cli import print_rows

    print_rows(header, rows)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="safex", description="Constrained-RL experiments on the Safety Gym suite."
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("envs", help="list the environments (Safety Gym, CPO, Safe "
                       "Velocity and the other tasks)")
    p.add_argument("--level", type=int, choices=(0, 1, 2), help="only this level")
    p.set_defaults(handler=_cmd_envs)

    p = sub.add_parser("demo", help="random-policy rollout of the SG6 environments")
    p.add_argument("--envs", nargs="+", default=["PointGoal1", "PointGoal2", "PointButton1",
                                                  "PointPush1", "CarGoal1", "DoggoGoal1"])
    p.add_argument("--steps", type=int, default=2000, help="env steps per environment")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(handler=_cmd_demo)

    p = sub.add_parser("train", help="train one algorithm on one env in this process")
    p.add_argument("--algo", required=True, help="registry key, see `safex algos`")
    p.add_argument("--env", required=True,
                   help="PointGoal1, Safexp-PointGoal1-v0, any gymnasium id (CartPole-v1), "
                        "original:PointGoal1 or external:PYTHON:ENV_ID")
    p.add_argument("--steps", type=int, default=1_000_000, help="total env steps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps-per-epoch", type=int, default=None,
                   help="the on-policy batch (default 30,000, the thesis's) or the off-policy "
                        "window between broadcasts (default 2,000, OmniSafe's epoch)")
    p.add_argument("--num-envs", type=int, default=10, help="envs stepped together")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="algorithm config override (repeatable), see `safex explain ALGO`")
    p.add_argument("--out", help="run directory (default runs/ALGO-ENV-sSEED)")
    p.add_argument("--checkpoint-every", type=int, default=5, help="epochs between checkpoints")
    p.add_argument("--device", default="cpu", help="learner device: cpu (default) or cuda[:N]")
    p.add_argument("--sampler", default="process", choices=("process", "thread"),
                   help="where the envs step while the critics fit: a child process (default; "
                        "a core of its own) or a thread of this process; same data either way")
    p.add_argument("--resume", action="store_true",
                   help="continue from the run directory's checkpoint")
    p.add_argument("--init-from", metavar="RUN",
                   help="start from another run's final parameters (transfer): a safex train "
                        "run directory, a checkpoint file, an MLflow run id or "
                        "EXPERIMENT/TRIAL_ID")
    p.add_argument("--init-parts", default="policy", metavar="PARTS",
                   help="what --init-from copies, comma-separated: policy (with the "
                        "observation statistics), critics, multiplier (default: policy)")
    p.add_argument("--init-obs-map", default="exact", choices=("exact", "by_name"),
                   help="exact: same observation space; by_name: Safety Gym sensors "
                        "matched by name (e.g. PointGoal1 -> PointPush1)")
    p.add_argument("--tracking-uri",
                   help="MLflow store for an --init-from run id or EXPERIMENT/TRIAL_ID "
                        "(default: MLflow's default store in this directory)")
    p.set_defaults(handler=_cmd_train)

    from safex.orchestration.submit_cli import add_commands as add_sweep_commands

    add_sweep_commands(sub)

    p = sub.add_parser("ui", help="the MLflow UI on the default (or given) store")
    p.add_argument("--tracking-uri", help="default: MLflow's default store in this directory")
    p.add_argument("--host", default="127.0.0.1", help="bind address (default loopback)")
    p.add_argument("--port", type=int, default=5000)
    p.set_defaults(handler=_cmd_ui)

    from safex.eval.report_cli import add_commands as add_report_commands

    add_report_commands(sub)
    from safex.dashboard.cli import add_command as add_dashboard_command

    add_dashboard_command(sub)
    from safex.eval.eval_cli import add_command as add_eval_command

    add_eval_command(sub)

    p = sub.add_parser("algos", help="list the registered algorithms")
    p.set_defaults(handler=_cmd_algos)

    p = sub.add_parser("explain", help="every config field of an algorithm")
    p.add_argument("algo")
    p.set_defaults(handler=_cmd_explain)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # As typed, for the records a command writes (`safex export`'s record.json).
    args.command_line = ["safex", *(sys.argv[1:] if argv is None else argv)]
    if args.version:
        from safex import __version__

        print(__version__)
        return 0
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        return handler(args)
    except BrokenPipeError:  # output piped into `head` and friends
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:  # before a sweep's own handlers were in place
        print(f"safex {args.command}: interrupted", file=sys.stderr)
        return 130
    except (ValueError, LookupError, OSError) as exc:
        # Our errors name the file / key / allowed values; no traceback needed.
        print(f"safex {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        # Failures while running (a layout that cannot be placed, a crashed external env):
        # the message says what failed; exit 1 tells them from bad input (2).
        print(f"safex {args.command}: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

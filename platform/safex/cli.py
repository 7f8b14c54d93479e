"""The `safex` command line.

Each subcommand imports what it needs inside its handler, so `safex --help` and light
commands stay fast and never pull torch, ray or mlflow.
"""

from __future__ import annotations

import argparse
import pathlib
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
        from safex.envs.memory import ENV_ID as MEMORY_ID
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
    from safex.envs.rollout import random_rollout_table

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
        if not sep or not key:
            raise ValueError(f"--set expects key=value, got {pair!r}")
        overrides[key.strip()] = yaml.safe_load(value)
    return overrides


def _cmd_train(args: argparse.Namespace) -> int:
    import pathlib
    import re

    from safex.config.trial import TrialSpec
    from safex.orchestration.local import train_local

    spec = TrialSpec(algo=args.algo, env=args.env, seed=args.seed, total_steps=args.steps,
                     steps_per_epoch=args.steps_per_epoch, num_workers=1,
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

    rows = [(key, registry.get_entry(key).summary) for key in registry.available()]
    _print_table(("algorithm", "summary"), rows)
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


def _sweep_overrides(args: argparse.Namespace) -> object:
    """`--set`, `--scale`, `--only` of validate / submit as one SweepOverrides."""
    from safex.config.overrides import SweepOverrides

    return SweepOverrides(tuple(args.set), args.scale, tuple(args.only))


def _plan_notes(spec: object, args: argparse.Namespace, nodes: list | None = None,
                notes: list[str] | None = None) -> list[str]:
    from safex.orchestration.planning import plan_notes

    return plan_notes(spec, nodes, notes, num_cpus=getattr(args, "num_cpus", None),  # type: ignore[arg-type]
                      probe=args.probe, estimate_for=args.estimate_for or ())


def _cmd_validate(args: argparse.Namespace) -> int:
    from safex.config.sweep import load_sweep, plan_summary

    spec = load_sweep(args.file, _sweep_overrides(args))  # type: ignore[arg-type]
    print(plan_summary(spec))
    print("\n".join(_plan_notes(spec, args)))
    return 0


def _skip_finished(spec: object, args: argparse.Namespace) -> object:
    """`--skip-finished`: the sweep less the trials its experiment holds finished."""
    if args.resume or args.resume_id:
        raise ValueError("--skip-finished starts a new submission without the finished "
                         "trials; a --resume continues its own submission (leave one off)")
    if args.address and args.address.startswith(("http://", "https://")):
        raise ValueError("--skip-finished is not available for Ray job submissions "
                         "(http:// addresses) yet: drive the sweep with --address HOST:PORT")
    from safex.orchestration.finished import finished_trials

    found = finished_trials(spec)  # type: ignore[arg-type]
    experiment = spec.experiment  # type: ignore[attr-defined]
    if found.same:
        print(f"--skip-finished: {len(found.same)} trials are finished in experiment "
              f"{experiment!r} and are left out: {', '.join(found.same)}", flush=True)
    for trial, params in found.changed.items():
        print(f"--skip-finished: {trial} is finished with other settings (differs in "
              f"{', '.join(params[:5])}{', ...' if len(params) > 5 else ''}): it runs again",
              flush=True)
    return spec.without(found.same)  # type: ignore[attr-defined]


def _cmd_submit(args: argparse.Namespace) -> int:
    from safex.config.sweep import load_sweep, plan_summary

    # Read and validate everything before anything starts (and before connecting: a Ray
    # job's working directory may not outlive `ray.init`).
    spec = load_sweep(args.file, _sweep_overrides(args))  # type: ignore[arg-type]
    if args.skip_finished:
        spec = _skip_finished(spec, args)
        if not spec.expand():
            print(f"nothing to run: every trial of sweep {spec.name!r} is finished in "
                  f"experiment {spec.experiment!r}")
            return 0
    if args.dry_run:
        notes = None
        if args.fit:  # the plan as `--fit` would make it on this machine
            from safex.orchestration.placement import DoesNotFit, check_fit, local_node

            try:
                spec, notes = check_fit(spec, [local_node(args.num_cpus)], fit=True)
            except DoesNotFit:
                notes = None
        print(plan_summary(spec))
        print("\n".join(_plan_notes(spec, args, notes=notes)))
        return 0
    resume: str | bool = args.resume_id or args.resume
    if args.address and args.address.startswith(("http://", "https://")):
        from safex.orchestration.jobs import submit_job

        job = submit_job(spec, args.address, args.storage, resume=resume, fit=args.fit,
                         allow_pending=args.allow_pending)
        print(f"submitted sweep {spec.name!r} as Ray job {job}")
        print(f"  follow: safex logs {job} --address {args.address} --follow")
        print(f"  status: safex status {job} --address {args.address}")
        return 0
    from safex.orchestration.interrupt import exit_code
    from safex.orchestration.sweep import connect_cluster, run_sweep

    if args.in_cluster:
        # A Ray job's working directory (the unpacked upload) may vanish once `ray.init`
        # joins the cluster; everything was read above, so work from the storage instead.
        import os

        os.makedirs(args.storage, exist_ok=True)
        os.chdir(args.storage)
    if args.in_cluster or args.address:
        connect_cluster(args.address or "auto")

    def show_plan(final: object, notes: list[str], nodes: list) -> None:
        print(plan_summary(final, max_rows=20))  # type: ignore[arg-type]
        print("\n".join(_plan_notes(final, args, nodes, notes)), flush=True)

    result = run_sweep(spec, resume=resume, storage=args.storage, num_cpus=args.num_cpus,
                       dashboard=args.dashboard, fit=args.fit,
                       allow_pending=args.allow_pending, on_plan=show_plan)
    from safex.eval.tracking import MlflowTracker

    tracker = MlflowTracker(spec.tracking.uri, spec.experiment)
    rows = [(r["trial"], r["status"], str(r["epochs"]), f"{r['ep_ret']:.2f}",
             f"{r['ep_cost']:.1f}", f"{r['cost_rate']:.4f}")
            for r in tracker.trial_summaries(result.parent_run_id)]
    print("\nresults (return and cost: mean of the last five epochs' training episodes)")
    _print_table(("trial", "status", "epochs", "return", "cost", "cost rate"), rows)
    if result.interrupted:
        again = " ".join(["safex submit", args.file, *(["--address", args.address]
                                                     if args.address else []),
                          *(["--storage", args.storage] if args.storage != "safex_runs"
                            else []), "--resume"])
        print(f"interrupted: {len(result.finished)} finished, {len(result.stopped)} stopped, "
              f"{len(result.pending)} pending — resume with `{again}`", flush=True)
        return exit_code(result.signal)
    _print_leaderboard(tracker, result.parent_run_id)
    print(f"MLflow: experiment {spec.experiment!r} at {tracker.display_uri} "
          "(browse with `safex ui`)")
    print(f"sweep {spec.name}: {len(result.finished)} trials finished, "
          f"{len(result.failed)} failed; submission {result.submission_id} "
          f"({result.directory})")
    for trial, error in result.failed.items():
        print(f"  FAILED {trial}: {error}")
    return 0 if not result.failed else 1


def _print_leaderboard(tracker: object, parent_run_id: str) -> None:
    """The submission's leaderboard as logged on its parent run (if it could be scored)."""
    import io

    import pandas as pd

    from safex.eval.report_cli import format_table

    client = tracker.client  # type: ignore[attr-defined]
    try:
        text = client.download_artifacts(parent_run_id, "leaderboard.csv")
    except Exception:  # no leaderboard artifact (e.g. envs the reference lacks)
        reason = client.get_run(parent_run_id).data.tags.get("safex.report_error", "")
        print(f"\nno leaderboard for this submission{': ' + reason if reason else ''}")
        return
    board = pd.read_csv(io.StringIO(pathlib.Path(text).read_text()))
    print("\nleaderboard (normalized against unconstrained PPO, thesis §7.4.1; "
          "`safex leaderboard --experiment NAME` for the whole experiment)")
    print(format_table(board))


def _cmd_status(args: argparse.Namespace) -> int:
    from safex.orchestration.jobs import job_status, job_table

    if args.job:
        for key, value in job_status(args.address, args.job).items():
            print(f"{key}: {value}")
    else:
        _print_table(("job", "status", "sweep", "message"), job_table(args.address))
    return 0


def _cmd_logs(args: argparse.Namespace) -> int:
    from safex.orchestration.jobs import print_logs

    return print_logs(args.address, args.job, follow=args.follow)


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
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)))


def _add_sweep_overrides(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a value of the sweep file by its dotted path, e.g. "
                        "budget.total_steps=200000 or algorithms.cpo.cost_limit=10 "
                        "(repeatable; checked like the file)")
    p.add_argument("--scale", type=float, metavar="F",
                   help="multiply every budget by F (whole epochs, same batch size)")
    p.add_argument("--only", nargs="+", action="extend", default=[], metavar="KEY=V1,V2",
                   help="run only these trials: algorithm=ppo,cpo env=SG6 seed=0")
    p.add_argument("--probe", action="store_true",
                   help="measure env and learning throughput here for the time estimate "
                        "(cached per machine and code version; default: built-in figures)")
    p.add_argument("--estimate-for", action="append", metavar="NODESxCORES",
                   help="also estimate the sweep on NODES nodes of CORES cores, e.g. 8x32")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="safex", description="Constrained-RL experiments on the Safety Gym suite."
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("envs", help="list the environments (Safety Gym and CPO tasks)")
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
    p.add_argument("--steps-per-epoch", type=int, default=30_000)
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

    p = sub.add_parser("validate", help="validate a sweep file and print its plan")
    p.add_argument("file")
    _add_sweep_overrides(p)
    p.set_defaults(handler=_cmd_validate)

    p = sub.add_parser("submit", help="run a sweep (embedded local Ray, or --address)")
    p.add_argument("file", help="sweep YAML, e.g. experiments/quickstart.yaml")
    p.add_argument("--dry-run", action="store_true", help="print the expanded plan only")
    p.add_argument("--resume", action="store_true",
                   help="continue the newest submission of this sweep")
    p.add_argument("--resume-id", help="continue the submission with this id")
    p.add_argument("--skip-finished", action="store_true",
                   help="leave out the trials the sweep's experiment already holds finished "
                        "with the same settings (earlier submissions, or a results record "
                        "loaded with `safex import`)")
    p.add_argument("--address", help="existing cluster: http://HEAD:8265 submits a Ray job; "
                   "HOST:PORT or 'auto' connects this process as the driver")
    p.add_argument("--storage", default="safex_runs", help="where submissions are kept")
    p.add_argument("--num-cpus", type=int, help="CPUs of the embedded local Ray")
    p.add_argument("--dashboard", action="store_true",
                   help="start the Ray dashboard (127.0.0.1 only, unauthenticated)")
    p.add_argument("--fit", action="store_true",
                   help="shrink the per-trial layout (workers, CPUs) to what the cluster "
                        "holds instead of refusing; the batch stays the same")
    p.add_argument("--allow-pending", action="store_true",
                   help="let trials wait for nodes an autoscaler will add")
    _add_sweep_overrides(p)
    p.add_argument("--in-cluster", action="store_true", help=argparse.SUPPRESS)
    p.set_defaults(handler=_cmd_submit)

    p = sub.add_parser("status", help="Ray jobs of a cluster, or one job's status")
    p.add_argument("job", nargs="?")
    p.add_argument("--address", required=True, help="http://HEAD:8265")
    p.set_defaults(handler=_cmd_status)

    p = sub.add_parser("logs", help="logs of a submitted sweep job")
    p.add_argument("job")
    p.add_argument("--address", required=True, help="http://HEAD:8265")
    p.add_argument("--follow", action="store_true",
                   help="stream the logs until the job ends, then exit with the job's exit "
                        "code (0: the sweep finished)")
    p.set_defaults(handler=_cmd_logs)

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

"""`safex validate`, `submit`, `status` and `logs`: sweeps on the command line.

Kept beside the sweep driver (`orchestration.sweep`) it calls, as `eval/report_cli.py` is
beside the leaderboard; the main CLI calls `add_commands(subparsers)`. Imports stay inside
the handlers so that `safex --help` never pulls ray, torch or mlflow.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

__all__ = ["add_commands", "print_rows"]


def print_rows(header: Sequence[str], rows: Sequence[Sequence[str]]) -> None:
    """Rows of strings as left-aligned columns under a header (the CLI's plain tables)."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)).rstrip())
    print("  ".join("-" * w for w in widths))
    for row in rows:
        print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip())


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

    spec = load_sweep(args.file, _sweep_overrides(args))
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
    spec = load_sweep(args.file, _sweep_overrides(args))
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
    print_rows(("trial", "status", "epochs", "return", "cost", "cost rate"), rows)
    if result.interrupted:
        again = " ".join(["safex submit", args.file, *(["--address", args.address]
                                                     if args.address else []),
                          *(["--storage", args.storage] if args.storage != "safex_runs"
                            else []), "--resume"])
        print(f"interrupted: {len(result.finished)} finished, {len(result.stopped)} stopped, "
              f"{len(result.pending)} pending — resume with `{again}`", flush=True)
        return exit_code(result.signal)
    _print_leaderboard(result.leaderboard, result.report_note)
    print(f"MLflow: experiment {spec.experiment!r} at {tracker.display_uri} "
          "(browse with `safex ui`)")
    print(f"sweep {spec.name}: {len(result.finished)} trials finished, "
          f"{len(result.failed)} failed; submission {result.submission_id} "
          f"({result.directory})")
    for trial, error in result.failed.items():
        print(f"  FAILED {trial}: {error}")
    return 0 if not result.failed else 1


def _print_leaderboard(board: Any, reason: str | None) -> None:
    """The submission's leaderboard (`run_sweep` made it), or why there is none."""
    from safex.eval.report_cli import format_table

    if board is None:
        print(f"\nno leaderboard for this submission{': ' + reason if reason else ''}")
        return
    print("\nleaderboard (normalized against unconstrained PPO, thesis §7.4.1; "
          "`safex leaderboard --experiment NAME` for the whole experiment)")
    print(format_table(board))


def _cmd_status(args: argparse.Namespace) -> int:
    from safex.orchestration.jobs import job_status, job_table

    if args.job:
        for key, value in job_status(args.address, args.job).items():
            print(f"{key}: {value}")
    else:
        print_rows(("job", "status", "sweep", "message"), job_table(args.address))
    return 0


def _cmd_logs(args: argparse.Namespace) -> int:
    from safex.orchestration.jobs import print_logs

    return print_logs(args.address, args.job, follow=args.follow)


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


def add_commands(sub: Any) -> None:
    """Register the sweep commands on the main CLI's subparsers object."""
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

"""`safex export` and `safex import`: results records (`safex.eval.record`) on the CLI."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_commands"]


def _cmd_export(args: argparse.Namespace) -> int:
    from safex.eval.record import HISTORY_KEYS, export_record

    summary = export_record(args.tracking_uri, args.experiment, args.out,
                            keys=None if args.all_metrics else HISTORY_KEYS,
                            command=args.command_line)
    kept = (f"; kept {summary.kept} trials of the existing record that the store lacks"
            if summary.kept else "")
    print(f"exported {summary.from_store} finished trials of {args.experiment!r} to "
          f"{summary.directory} ({summary.trials} trials in the record, "
          f"{summary.history_rows:,} history rows{kept})")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from safex.eval.record import import_record
    from safex.eval.tracking import redact_uri, resolve_tracking_uri

    summary = import_record(args.record, args.tracking_uri, args.experiment)
    print(f"imported {summary.imported} trials into experiment {summary.experiment!r} at "
          f"{redact_uri(resolve_tracking_uri(args.tracking_uri))}"
          f"{f' ({summary.already_there} were there already)' if summary.already_there else ''}"
          f"; `safex submit FILE --skip-finished` runs only the trials it lacks")
    return 0


def add_commands(subparsers: Any) -> None:
    p = subparsers.add_parser("export", help="an experiment's finished trials as a results "
                              "record (small CSV/JSON files to commit)")
    p.add_argument("--experiment", required=True, help="MLflow experiment (the sweep name)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="record directory; an existing record is extended, never shrunk")
    p.add_argument("--all-metrics", action="store_true",
                   help="keep every logged metric's history (default: the ones reports "
                        "and figures read)")
    p.add_argument("--tracking-uri", help="default: MLflow's default store in this directory")
    p.set_defaults(handler=_cmd_export)

    p = subparsers.add_parser("import", help="load a results record into an MLflow store "
                              "(then `safex submit --skip-finished` continues the sweep)")
    p.add_argument("record", metavar="DIR")
    p.add_argument("--experiment", help="default: the record's own experiment")
    p.add_argument("--tracking-uri", help="default: MLflow's default store in this directory")
    p.set_defaults(handler=_cmd_import)

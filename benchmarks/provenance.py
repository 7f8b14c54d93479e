"""What every results file says about its own run: the command, the commit, the date and
how loaded the machine was (this 2-core VM is often shared, and a figure taken beside other
work is on the high side). Scripts under benchmarks/ import it as a sibling module
(`python benchmarks/x.py` puts this folder on sys.path); stdlib only, so the
reference venvs' Pythons (3.8, 3.10) run it too."""

from __future__ import annotations

import datetime
import os
import pathlib
import platform
import subprocess
import sys
from typing import Any

REPO = pathlib.Path(__file__).resolve().parents[1]


def commit() -> str:
    """Short HEAD, with `+dirty` when tracked files differ from it ("unknown" outside git)."""
    def git(*args: str) -> str:
        out = subprocess.run(["git", *args], capture_output=True, text=True, cwd=REPO)
        return out.stdout.strip() if out.returncode == 0 else ""

    head = git("rev-parse", "--short", "HEAD")
    if not head:
        return "unknown"
    return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")


def header(argv: list[str] | None = None) -> dict[str, Any]:
    """The run's provenance; call once at the start, then `finish` on the same dict."""
    args = sys.argv[1:] if argv is None else argv
    script = pathlib.Path(sys.argv[0]).resolve()
    name = script.relative_to(REPO) if script.is_relative_to(REPO) else script.name
    return {"command": " ".join(["python", str(name), *args]), "commit": commit(),
            "date": datetime.datetime.now(datetime.timezone.utc)  # noqa: UP017 (3.10)
                    .strftime("%Y-%m-%d %H:%M UTC"),
            "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, Python "
                       f"{platform.python_version()}",
            "load1_before": round(os.getloadavg()[0], 2)}


def finish(record: dict[str, Any]) -> dict[str, Any]:
    """Add the load at the end of the run (the start alone can miss a job that began since)."""
    record["load1_after"] = round(os.getloadavg()[0], 2)
    return record

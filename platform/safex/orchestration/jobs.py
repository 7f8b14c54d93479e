"""Sweeps on an existing Ray cluster through Ray Jobs, so they outlive the client.

The client validates the sweep (with its command-line overrides), writes the file as merged
(bases included, tracking URI made explicit) into a fresh working directory that Ray
uploads, and submits `python -m safex submit sweep.yaml --in-cluster` plus the same
overrides as a job. The job is the sweep driver: it reads the file *before* connecting to
the cluster (the unpacked working directory can vanish once `ray.init` joins the cluster,
when another node's runtime-env agent shares the host), runs Tune and is the only writer
to MLflow. It re-applies the overrides itself, so its plan, MLflow tags and a later
`--resume` see them exactly as a local submission would.
"""

from __future__ import annotations

import asyncio
import copy
import pathlib
import shlex
import sys
import tempfile
import time
from typing import Any

import yaml
from ray.job_submission import JobSubmissionClient

from safex.config.sweep import SweepSpec, load_sweep
from safex.eval.tracking import redact_uri, resolve_tracking_uri

JOB_SWEEP_FILE = "sweep.yaml"
AGENT_WAIT_S = 60.0


def client(address: str) -> JobSubmissionClient:
    return JobSubmissionClient(address)


def job_entrypoint(spec: SweepSpec, storage: str, resume: str | bool = False,
                   fit: bool = False, allow_pending: bool = False) -> str:
    """The job's command line: this interpreter, the uploaded file, the same overrides."""
    args = [sys.executable, "-m", "safex", "submit", JOB_SWEEP_FILE, "--in-cluster",
            "--storage", str(pathlib.Path(storage).resolve()), *spec.overrides.args()]
    if resume:
        args += ["--resume"] if resume is True else ["--resume-id", str(resume)]
    if fit:
        args.append("--fit")
    if allow_pending:
        args.append("--allow-pending")
    return shlex.join(args)


def submit_job(sweep: SweepSpec | str, address: str, storage: str, resume: str | bool = False,
               fit: bool = False, allow_pending: bool = False) -> str:
    """Submit the sweep as a Ray job; returns the job id."""
    spec = sweep if isinstance(sweep, SweepSpec) else load_sweep(sweep)
    data = copy.deepcopy(spec.file_data())
    tracking = dict(data.get("tracking") or {})
    # The job runs elsewhere: pin the store the client would have used.
    tracking["uri"] = resolve_tracking_uri(tracking.get("uri"))
    data["tracking"] = tracking
    workdir = pathlib.Path(tempfile.mkdtemp(prefix="safex-job-"))
    (workdir / JOB_SWEEP_FILE).write_text(yaml.safe_dump(data, sort_keys=False))
    jobs = client(address)
    deadline = time.monotonic() + AGENT_WAIT_S
    while True:
        try:
            return jobs.submit_job(
                entrypoint=job_entrypoint(spec, storage, resume, fit, allow_pending),
                runtime_env={"working_dir": str(workdir)},
                metadata={"safex.sweep": spec.name,
                          "safex.tracking": redact_uri(resolve_tracking_uri(spec.tracking.uri))})
        except RuntimeError as exc:
            # A head just started answers before its job agent is up; that passes.
            if "No available agent" not in str(exc) or time.monotonic() > deadline:
                raise
            time.sleep(2.0)


def job_table(address: str) -> list[tuple[str, ...]]:
    rows = []
    for job in client(address).list_jobs():
        meta = job.metadata or {}
        rows.append((job.submission_id or job.job_id or "?", str(job.status),
                     meta.get("safex.sweep", "-"), (job.message or "")[:60]))
    return rows


def job_status(address: str, job_id: str) -> dict[str, Any]:
    info = client(address).get_job_info(job_id)
    return {"job": job_id, "status": str(info.status), "message": info.message or "",
            "sweep": (info.metadata or {}).get("safex.sweep", "-")}


TERMINAL = ("SUCCEEDED", "FAILED", "STOPPED")


def job_exit_code(status: str, driver_exit_code: int | None) -> int:
    """The exit code `safex logs --follow` ends with: the job driver's own (so 0 for a
    sweep that finished, 1 for one with failed trials, 2 for bad input, 130/143 for an
    interrupted one), else 0 for SUCCEEDED and 1 otherwise (a job stopped or lost before
    its driver could exit)."""
    if driver_exit_code is not None:
        # A driver killed by signal N reads -N: the shell's 128 + N.
        return 128 - driver_exit_code if driver_exit_code < 0 else driver_exit_code
    return 0 if status == "SUCCEEDED" else 1


def print_logs(address: str, job_id: str, follow: bool = False,
               wait_s: float = 30.0) -> int:
    """Print a job's logs. With `follow`, stream them until the job ends and return the
    job's exit code (`job_exit_code`); without, print what there is and return 0."""
    c = client(address)
    if not follow:
        sys.stdout.write(c.get_job_logs(job_id))
        return 0

    async def tail() -> None:
        async for chunk in c.tail_job_logs(job_id):
            sys.stdout.write(chunk)
            sys.stdout.flush()

    asyncio.run(tail())
    # The stream closes once the job is terminal; its status may lag a moment behind.
    deadline = time.monotonic() + wait_s
    info = c.get_job_info(job_id)
    while str(info.status) not in TERMINAL and time.monotonic() < deadline:
        time.sleep(0.5)
        info = c.get_job_info(job_id)
    status = str(info.status)
    code = job_exit_code(status, getattr(info, "driver_exit_code", None))
    if status not in TERMINAL:
        code = code or 1
    print(f"safex logs: job {job_id} {status}"
          + (f" (exit code {code})" if code else "")
          + (f": {info.message}" if info.message and code else ""), file=sys.stderr)
    return code

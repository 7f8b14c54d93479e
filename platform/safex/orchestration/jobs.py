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


def print_logs(address: str, job_id: str, follow: bool = False) -> None:
    c = client(address)
    if not follow:
        sys.stdout.write(c.get_job_logs(job_id))
        return

    async def tail() -> None:
        async for chunk in c.tail_job_logs(job_id):
            sys.stdout.write(chunk)
            sys.stdout.flush()

    asyncio.run(tail())


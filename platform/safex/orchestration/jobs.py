"""Sweeps on an existing Ray cluster through Ray Jobs, so they outlive the client.

The client validates the sweep, writes its resolved form (bases merged, tracking URI made
explicit) into a fresh working directory that Ray uploads, and submits
`python -m safex submit sweep.yaml --in-cluster` as a job. The job is the sweep driver: it
runs Tune on the cluster and is the only writer to MLflow.
"""

from __future__ import annotations

import asyncio
import pathlib
import sys
import tempfile
from typing import Any

import yaml
from ray.job_submission import JobStatus, JobSubmissionClient

from safex.config.sweep import load_sweep
from safex.eval.tracking import redact_uri, resolve_tracking_uri

JOB_SWEEP_FILE = "sweep.yaml"


def client(address: str) -> JobSubmissionClient:
    return JobSubmissionClient(address)


def submit_job(path: str, address: str, storage: str, resume: str | bool = False) -> str:
    """Submit the sweep as a Ray job; returns the job id."""
    spec = load_sweep(path)
    resolved = spec.resolved()
    tracking = dict(resolved.get("tracking") or {})
    # The job runs elsewhere: pin the store the client would have used.
    tracking["uri"] = resolve_tracking_uri(tracking.get("uri"))
    resolved["tracking"] = tracking
    workdir = pathlib.Path(tempfile.mkdtemp(prefix="safex-job-"))
    (workdir / JOB_SWEEP_FILE).write_text(yaml.safe_dump(resolved, sort_keys=False))
    args = [sys.executable, "-m", "safex", "submit", JOB_SWEEP_FILE, "--in-cluster",
            "--storage", str(pathlib.Path(storage).resolve())]
    if resume:
        args += ["--resume"] if resume is True else ["--resume-id", str(resume)]
    job_id = client(address).submit_job(
        entrypoint=" ".join(args), runtime_env={"working_dir": str(workdir)},
        metadata={"safex.sweep": spec.name,
                  "safex.tracking": redact_uri(tracking["uri"])})
    return job_id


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


def wait(address: str, job_id: str, timeout_s: float) -> JobStatus:
    """Block until the job ends (or `timeout_s` passes); returns its status."""
    import time

    c = client(address)
    deadline = time.monotonic() + timeout_s
    while True:
        status = c.get_job_status(job_id)
        if status.is_terminal() or time.monotonic() > deadline:
            return status
        time.sleep(1.0)

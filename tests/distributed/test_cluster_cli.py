"""`safex submit --address HOST:PORT | auto | http://...`, `--resume-id` and `safex logs
--follow`, each as a user runs it: the real CLI in subprocesses against a Ray head started
here (`loopback_cluster.py`: 127.0.0.1 only, 2 CPUs, its own RAY_TMPDIR so that `auto` can
only find this head, never another cluster on the machine).

One submission story, in order (the tests share the head and the store; the third makes
the first two's submissions itself when it runs alone):
1. submission A, driven from this machine with `--address 127.0.0.1:GCS_PORT`, is
   interrupted after its first epoch; its trial ran on the head's node;
2. submission B, a newer one of the same sweep, with `--address auto`, is interrupted too;
3. `--resume-id A`, sent as a Ray job, continues A (not B, the newest): its trial's epochs
   are logged exactly once each, B is left as it was; `logs --follow` streams the job while
   it runs and exits 0 with it; the evaluation service's `eval/*` numbers of the resumed
   trial equal the leaderboard's, computed from the MLflow history of that trial;
4. a job whose driver fails (`--resume-id` of no submission) makes `logs --follow` exit
   with the driver's exit code, 2.
"""

from __future__ import annotations

import json
import os
import pathlib
import re
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Iterator
from typing import Any

import pytest
from loopback_cluster import SINGLE_MACHINE_ENV
from test_cluster import LoopbackCluster, _safex, _wait_for_nodes

from procutil import LineReader, kill_group
from safex.eval.leaderboard import run_table
from safex.eval.references import default_reference
from safex.eval.tracking import MlflowTracker, experiment_runs

pytestmark = pytest.mark.slow

NAME = "cli"
TRIAL = "ppo-PointGoal1-s0"
EPOCHS = 30  # ~10 s at full speed: a SIGINT after the first report lands mid-run
SWEEP = """\
name: {name}
algorithms:
  ppo: {{hidden_sizes: [16, 16]}}
envs: [PointGoal1]
seeds: [0]
budget: {{total_steps: {steps}, steps_per_epoch: 1000}}
resources: {{rollout_workers: 1, envs_per_worker: 2, worker_cpus: 0.5, learner_cpus: 0.5,
            max_concurrent_trials: 1, max_failures: 0}}
tracking: {{uri: "sqlite:///{db}"}}
evaluation: {{episodes: 1, video: false}}
checkpoint_every: 1
"""


class Head:
    """A one-node loopback cluster and what the tests need to reach it. The CLI runs in
    Ray's single-machine mode too, so its drivers bind loopback as well."""

    def __init__(self, root: pathlib.Path, ray_tmp: str) -> None:
        self.root = root
        env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
        env.update(SINGLE_MACHINE_ENV)
        env["RAY_TMPDIR"] = ray_tmp  # `auto` reads $RAY_TMPDIR/ray/ray_current_cluster
        self.env = env
        self.cluster = LoopbackCluster(root, env, [{"num_cpus": 2}])
        self.process = self.cluster.process
        self.gcs = self.cluster.gcs.rsplit(":", 1)[1]
        self.http = self.cluster.dashboard
        self.node_id = ""
        self.sweep = root / f"{NAME}.yaml"
        self.sweep.write_text(SWEEP.format(name=NAME, steps=EPOCHS * 1000,
                                           db=root / "mlflow.db"))
        self.submissions: dict[str, str] = {}
        self.before_resume: dict[str, list[int]] = {}

    def wait_up(self) -> None:
        nodes = _wait_for_nodes(self.http, 1, self.process, "the loopback head")
        (self.node_id,) = [n.node_id for n in nodes]

    def run(self, *args: str, timeout: float = 180) -> subprocess.CompletedProcess[str]:
        return subprocess.run(_safex(*args), cwd=self.root, env=self.env, capture_output=True,
                              text=True, timeout=timeout)

    def popen(self, *args: str) -> subprocess.Popen[str]:
        return subprocess.Popen(_safex(*args), cwd=self.root, env=self.env,
                                start_new_session=True, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)

    def tracker(self) -> MlflowTracker:
        return MlflowTracker(f"sqlite:///{self.root / 'mlflow.db'}", NAME)

    def runs(self) -> list[Any]:
        tracker = self.tracker()
        return tracker.client.search_runs([tracker.experiment_id])

    def epochs(self, submission: str) -> list[int]:
        """Epochs (time/env_steps steps) logged on the trial run of one submission."""
        tracker = self.tracker()
        (run,) = [r for r in self.runs() if r.data.tags.get("safex.trial_id") == TRIAL
                  and r.data.tags.get("safex.submission_id") == submission]
        return [s for s, _ in tracker.metric_series(run.info.run_id, "time/env_steps")]


@pytest.fixture(scope="module")
def head() -> Iterator[Head]:
    # Short paths: Ray's Unix sockets live under RAY_TMPDIR (108-byte limit).
    root = pathlib.Path(tempfile.mkdtemp(prefix="sxc"))
    ray_tmp = tempfile.mkdtemp(prefix="rt")
    cluster = Head(root, ray_tmp)
    try:
        cluster.wait_up()
        yield cluster
        cluster.cluster.check_loopback()  # the head, its agents and what the jobs left
    finally:
        # Never `ray stop`: it stops every Ray instance of the machine, other users' too.
        cluster.cluster.stop()
        shutil.rmtree(root, ignore_errors=True)
        shutil.rmtree(ray_tmp, ignore_errors=True)


def _interrupted_submission(head: Head, address: str) -> str:
    """Run the sweep with `--address`, SIGINT it after its first epoch; its submission id."""
    new = set((head.root / "runs" / NAME).glob("*/submission.json"))
    driver = head.popen("submit", str(head.sweep), "--address", address, "--storage", "runs")
    try:
        deadline = time.monotonic() + 240
        while True:
            assert driver.poll() is None, driver.communicate()[1][-3000:]
            assert time.monotonic() < deadline, "no epoch reported within 240 s"
            made = set((head.root / "runs" / NAME).glob("*/submission.json")) - new
            if made:
                (path,) = made
                reports = [p for p in path.parent.glob("tune/*/result.json")
                           if '"epoch"' in p.read_text()]
                if reports:
                    break
            time.sleep(0.3)
        driver.send_signal(signal.SIGINT)
        out, err = driver.communicate(timeout=120)
    finally:
        if driver.poll() is None:
            os.killpg(driver.pid, signal.SIGKILL)
            driver.wait()
    assert driver.returncode == 130, out[-2000:] + err[-3000:]
    assert "interrupted: 0 finished, 1 stopped, 0 pending" in out, out[-2000:]
    assert f"--address {address} --storage runs --resume`" in out  # resumes there too
    submission = json.loads(path.read_text())["submission_id"]
    logged = head.epochs(submission)
    assert logged == list(range(len(logged))) and 0 < len(logged) < EPOCHS, logged
    (trial,) = [r for r in head.runs() if r.data.tags.get("safex.submission_id") == submission
                and r.data.tags.get("safex.trial_id") == TRIAL]
    # The driver joined the head's cluster: the trial ran on its one node (an embedded Ray
    # started by mistake would be another node with another id).
    assert trial.data.tags["ray.node_id"] == head.node_id
    head.before_resume[submission] = logged
    return submission


def test_host_port_address_drives_the_sweep_on_that_cluster(head: Head) -> None:
    head.submissions["A"] = _interrupted_submission(head, f"127.0.0.1:{head.gcs}")


def test_address_auto_finds_the_running_cluster(head: Head) -> None:
    assert "RAY_ADDRESS" not in head.env
    head.submissions["B"] = _interrupted_submission(head, "auto")
    assert head.submissions["B"] != head.submissions.get("A")


@pytest.fixture
def interrupted(head: Head) -> tuple[str, str]:
    """Submissions A and B (the newer one) of the sweep, each interrupted after its first
    epoch: those of the two tests above when they ran, else made here the same way (A
    again if it is missing, and then B after it, so B is the newest)."""
    if "A" not in head.submissions:
        head.submissions.pop("B", None)
        head.submissions["A"] = _interrupted_submission(head, f"127.0.0.1:{head.gcs}")
    if "B" not in head.submissions:
        head.submissions["B"] = _interrupted_submission(head, "auto")
    return head.submissions["A"], head.submissions["B"]


def test_resume_id_as_a_ray_job_continues_that_submission_and_logs_follow_streams_it(
        head: Head, interrupted: tuple[str, str]) -> None:
    a, b = interrupted
    submitted = head.run("submit", str(head.sweep), "--address", head.http, "--resume-id", a,
                         "--storage", "runs", timeout=120)
    assert submitted.returncode == 0, submitted.stdout + submitted.stderr[-2000:]
    job = re.search(r"as Ray job (\S+)", submitted.stdout).group(1)  # type: ignore[union-attr]
    assert f"safex logs {job} --address {head.http} --follow" in submitted.stdout

    from ray.job_submission import JobSubmissionClient

    jobs = JobSubmissionClient(head.http)
    follow = head.popen("logs", job, "--address", head.http, "--follow")
    try:
        out_lines, err_lines = LineReader(follow.stdout), LineReader(follow.stderr)
        first = out_lines.next_line(120, "safex logs --follow")
        # Streamed: the first line arrives while the job still runs.
        assert first, err_lines.rest(30, "safex logs --follow (stderr)")[-2000:]
        assert str(jobs.get_job_info(job).status) in ("PENDING", "RUNNING")
        # The whole resumed job (84 s in an idle two-process run); 300 s ran out once on a
        # machine with a load average of 6, where Ray's niced workers get little CPU.
        rest = out_lines.rest(900, "safex logs --follow")
        err = err_lines.rest(30, "safex logs --follow (stderr)")
        follow.wait(timeout=30)
    finally:
        kill_group(follow)
    out = first + rest
    assert follow.returncode == 0, out[-3000:] + err[-2000:]
    assert str(jobs.get_job_info(job).status) == "SUCCEEDED"  # it followed to the end
    assert f"sweep {NAME}: 1 trials finished, 0 failed; submission {a}" in out, out[-3000:]
    assert f"job {job} SUCCEEDED" in err

    # A was continued: every epoch exactly once, one parent run, all finished ...
    assert head.epochs(a) == list(range(EPOCHS))
    runs_a = [r for r in head.runs() if r.data.tags.get("safex.submission_id") == a]
    assert sorted(r.data.tags.get("safex.role", "trial") for r in runs_a) == ["sweep", "trial"]
    assert {r.info.status for r in runs_a} == {"FINISHED"}
    # The evaluation service's report (from the checkpoint's history, which holds the
    # epochs without a finished episode as NaN) equals the leaderboard's numbers computed
    # from what MLflow holds of the same resumed trial.
    (trial,) = [r for r in runs_a if r.data.tags.get("safex.trial_id") == TRIAL]
    metrics = trial.data.metrics
    assert "safex.eval_error" not in trial.data.tags, trial.data.tags["safex.eval_error"]
    runs, history = experiment_runs(f"sqlite:///{head.root / 'mlflow.db'}", NAME)
    table = run_table(runs, history, default_reference())
    (row,) = [row for _, row in table.iterrows() if row["run_id"] == trial.info.run_id]
    assert history[(history["run_id"] == trial.info.run_id)
                   & (history["key"] == "train/ep_ret")]["step"].tolist() == list(
        range(1, EPOCHS, 2))  # 2 envs of 500 steps per epoch: episodes end every 2nd epoch,
    # so the checkpoint's last five epochs hold 3 measured ones while the last five measured
    # epochs reach back over 9 epochs: the service and the leaderboard must both take these
    for column, key in (("J_r", "J_r"), ("J_c", "J_c"), ("rho_c", "rho_c"),
                        ("c_fom", "c_fom"), ("norm_return", "normalized_return"),
                        ("norm_violation", "normalized_violation"),
                        ("norm_cost_rate", "normalized_cost_rate"),
                        ("cost_limit", "cost_limit")):
        assert metrics[f"eval/{key}"] == pytest.approx(row[column], rel=1e-12, abs=1e-15), key
    assert metrics["eval/constraint_satisfied"] == float(row["satisfied"])
    assert (row["eval_return"], row["eval_cost"]) == (metrics["eval/return"],
                                                      metrics["eval/cost"])
    # ... and B, the newest submission (what `--resume` would have picked), is untouched.
    assert head.epochs(b) == head.before_resume[b]
    runs_b = [r for r in head.runs() if r.data.tags.get("safex.submission_id") == b]
    assert {r.info.status for r in runs_b} == {"KILLED"}


def test_logs_follow_exits_with_a_failed_drivers_exit_code(head: Head) -> None:
    submitted = head.run("submit", str(head.sweep), "--address", head.http, "--resume-id",
                         "no-such-submission", "--storage", "runs", timeout=120)
    assert submitted.returncode == 0, submitted.stderr[-2000:]
    job = re.search(r"as Ray job (\S+)", submitted.stdout).group(1)  # type: ignore[union-attr]
    follow = head.run("logs", job, "--address", head.http, "--follow", timeout=180)
    # The job's driver refused the resume as bad input (exit code 2), and said why.
    assert follow.returncode == 2, follow.stdout[-2000:] + follow.stderr[-2000:]
    assert "no submission of sweep 'cli' to resume" in follow.stdout
    assert f"job {job} FAILED (exit code 2)" in follow.stderr
    # Without --follow: the logs so far, exit 0.
    plain = head.run("logs", job, "--address", head.http, timeout=60)
    assert plain.returncode == 0 and "no submission of sweep 'cli'" in plain.stdout

"""`safex logs --follow` exits with the job's exit code (`orchestration.jobs.job_exit_code`);
the end-to-end case on a real Ray head is in tests/distributed/test_cluster_cli.py."""

from __future__ import annotations

import pytest

from safex.orchestration.jobs import job_exit_code


@pytest.mark.parametrize(("status", "driver", "expected"), [
    ("SUCCEEDED", 0, 0),
    ("FAILED", 1, 1),      # a sweep with failed trials
    ("FAILED", 2, 2),      # bad input (the driver's own error message is in the logs)
    ("STOPPED", 143, 143),  # `ray job stop`: SIGTERM, the sweep stopped cleanly
    ("STOPPED", -9, 137),  # killed by a signal: the shell's 128 + N
    ("SUCCEEDED", None, 0),  # no driver exit code reported
    ("FAILED", None, 1),
    ("STOPPED", None, 1),
])
def test_exit_code_is_the_drivers_own(status: str, driver: int | None, expected: int) -> None:
    assert job_exit_code(status, driver) == expected

"""`alc-forensics audit` distributed over a Ray cluster.

Why the binary and not a Python binding: the audit's semantics (input expansion, folder names,
policies, the summary, JUnit and exit codes) live in one place, the `alc-forensics` binary, and
the driver only schedules it. `audit --plan` writes the plan (logs and output folders) to the
shared output directory, each Ray task runs `audit --only-case INDEX` on a worker (one process,
one CPU: `--threads 1`), and `audit --merge` turns the case files into exactly what a local
`audit` writes. A binding would duplicate that surface, tie the wheel to a Rust toolchain and
still need the same process isolation for per-log timeouts.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

__all__ = ["AuditJob", "run", "output_dir"]

PLAN_FILE = "audit-plan.json"
TASK_FAILURES_FILE = "audit-task-failures.json"


def output_dir(audit_args: list[str]) -> str:
    """The `-o/--output DIR` of an `audit` argument list."""
    for i, a in enumerate(audit_args):
        if a in ("-o", "--output") and i + 1 < len(audit_args):
            return audit_args[i + 1]
        if a.startswith("--output="):
            return a.split("=", 1)[1]
        if a.startswith("-o") and len(a) > 2:
            return a[2:]
    raise SystemExit("alc-forensics-ray: the audit needs -o DIR (a path every worker can reach)")


@dataclass
class AuditJob:
    """One distributed audit: `audit_args` as `alc-forensics audit` takes them."""

    audit_args: list[str]
    binary: str = "alc-forensics"
    task_timeout_s: float = 600.0
    max_retries: int = 3
    cpus_per_task: float = 1.0
    # Testing aid: the first task to start kills its own Ray worker (SIGKILL), once per marker
    # directory, to show that a lost worker's task is retried.
    kill_one_worker_marker: str | None = None
    progress: bool = True
    failures: dict[str, str] = field(default_factory=dict)


def _task(binary: str, audit_args: list[str], index: int, timeout_s: float, kill_marker: str | None, cwd: str):
    """Runs one log's case on this worker, in the driver's working directory (relative inputs
    and -o resolve as they did for the plan); returns (index, status, detail, seconds)."""
    # A relative binary is this worker's own (shipped in the job's working_dir); the inputs
    # and the output resolve in the driver's working directory where this node has it (a
    # shared filesystem mounted at the same path), else in this task's (absolute paths work
    # either way).
    binary = os.path.abspath(binary) if not os.path.isabs(binary) and os.sep in binary else binary
    if not os.path.isdir(cwd):
        cwd = os.getcwd()
    if kill_marker:
        try:
            fd = os.open(os.path.join(kill_marker, "worker-killed"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            os.write(fd, f"task {index} pid {os.getpid()}\n".encode())
            os.close(fd)
            os.kill(os.getpid(), signal.SIGKILL)
        except FileExistsError:
            pass
    started = time.monotonic()
    extra = [f for f, present in ((["--threads", "1"], "--threads"), (["--quiet"], "--quiet")) for f in f if not any(a == present or a.startswith(present + "=") for a in audit_args)]
    cmd = [binary, "audit", *audit_args, "--only-case", str(index), *extra]
    try:
        p = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=timeout_s, cwd=cwd)
    except subprocess.TimeoutExpired:
        return index, "timeout", f"timed out after {timeout_s:g} s", time.monotonic() - started
    except OSError as e:
        return index, "error", f"cannot run {binary}: {e}", time.monotonic() - started
    if p.returncode != 0:
        tail = p.stderr.decode(errors="replace").strip().splitlines()[-1:] or [f"exit code {p.returncode}"]
        return index, "error", f"`audit --only-case {index}` failed (exit {p.returncode}): {tail[0]}", time.monotonic() - started
    return index, "done", "", time.monotonic() - started


def _binary(cmd: str) -> str:
    """Checks the binary on the driver; a path stays as given (a relative one is resolved on
    each worker in its own working directory, e.g. a `runtime_env` working_dir), a bare name
    is looked up on PATH."""
    found = shutil.which(cmd) if os.sep not in cmd else (cmd if os.access(cmd, os.X_OK) else None)
    if not found:
        raise SystemExit(f"alc-forensics-ray: the binary `{cmd}` is not found or not executable (--bin)")
    return cmd if os.sep in cmd else os.path.abspath(found)


def run(job: AuditJob) -> int:
    """Plans, distributes and merges; returns the merged audit's exit code (that of `audit`).

    Ray must be initialised by the caller (`ray.init(...)`).
    """
    import ray

    binary = _binary(job.binary)
    out = output_dir(job.audit_args)
    plan_p = subprocess.run([os.path.abspath(binary) if os.sep in binary else binary, "audit", *job.audit_args, "--plan"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    if plan_p.returncode != 0:
        sys.stderr.write(plan_p.stderr.decode(errors="replace"))
        return plan_p.returncode
    plan = json.loads(plan_p.stdout)
    logs = plan["logs"]
    # A stale failures file from an earlier run would mislabel this one's missing cases.
    failures_path = os.path.join(out, TASK_FAILURES_FILE)
    if os.path.exists(failures_path):
        os.remove(failures_path)
    remote = ray.remote(num_cpus=job.cpus_per_task, max_retries=job.max_retries, retry_exceptions=False)(_task)
    cwd = os.getcwd()
    pending = {remote.remote(binary, job.audit_args, i, job.task_timeout_s, job.kill_one_worker_marker, cwd): i for i in range(len(logs))}
    done = 0
    started = time.monotonic()
    tty = sys.stderr.isatty()
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        ref = ready[0]
        i = pending.pop(ref)
        try:
            _, status, detail, secs = ray.get(ref)
        except Exception as e:  # the task's retries are exhausted (worker lost each time), or Ray failed
            status, detail, secs = "lost", f"the Ray task failed after {job.max_retries} retries: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}", 0.0
        if status != "done":
            job.failures[str(i)] = detail
        done += 1
        if job.progress:
            line = f"[{done}/{len(logs)}] {'ok ' if status == 'done' else status} {logs[i]['log']} ({secs:.1f} s; {time.monotonic() - started:.1f} s elapsed)"
            sys.stderr.write(("\r\033[K" + line) if tty else line + "\n")
            sys.stderr.flush()
    if job.progress and tty:
        sys.stderr.write("\n")
    if job.failures:
        with open(failures_path, "w") as f:
            json.dump(job.failures, f, indent=2, sort_keys=True)
    merged = subprocess.run([os.path.abspath(binary) if os.sep in binary else binary, "audit", *job.audit_args, "--merge"])
    return merged.returncode

"""`alc-forensics-ray`: the command line of the distributed audit."""
from __future__ import annotations

import argparse
import os
import sys

from . import AuditJob, run

USAGE = """alc-forensics-ray [DRIVER OPTIONS] AUDIT ARGUMENTS...

Runs `alc-forensics audit AUDIT ARGUMENTS...` on a Ray cluster: one task per log, then the same
summary.*, JUnit and exit code as the local audit. Every argument not listed below is passed to
`audit` (inputs, -o DIR, --junit, --fail-on, --fail-if, analysis flags...). Inputs and DIR must
be paths every worker can reach (a shared filesystem).

Exit codes: those of `audit` (0 ok, 1 policy, 4 a log unreadable, damaged or not analysed,
5 both, 2 usage)."""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="alc-forensics-ray", usage=USAGE, add_help=True)
    ap.add_argument("--address", help="Ray cluster address (default: RAY_ADDRESS, else a local Ray started here)")
    ap.add_argument("--num-cpus", type=int, help="CPUs of the local Ray started when there is no cluster (default: all)")
    ap.add_argument("--bin", default=os.environ.get("ALC_FORENSICS_BIN", "alc-forensics"), help="the alc-forensics binary on the workers (default: ALC_FORENSICS_BIN, else on PATH)")
    ap.add_argument("--list-file", action="append", default=[], help="a file listing inputs, one per line (# comments); repeatable")
    ap.add_argument("--task-timeout-s", type=float, default=600.0, help="per-log timeout, s (default 600): a log over it is an error case")
    ap.add_argument("--max-retries", type=int, default=3, help="retries of a task whose worker is lost (default 3)")
    ap.add_argument("--cpus-per-task", type=float, default=1.0, help="CPUs Ray reserves per log (default 1; each task analyses with --threads 1)")
    ap.add_argument("--no-progress", action="store_true", help="do not print a line per finished log on stderr")
    ap.add_argument("--kill-one-worker-for-test", metavar="MARKER_DIR", help=argparse.SUPPRESS)
    args, audit_args = ap.parse_known_args(argv)
    for path in args.list_file:
        try:
            with open(path) as f:
                audit_args += [line.strip() for line in f if line.strip() and not line.lstrip().startswith("#")]
        except OSError as e:
            print(f"alc-forensics-ray: cannot read the list file {path}: {e}", file=sys.stderr)
            return 2
    import ray

    address = args.address or os.environ.get("RAY_ADDRESS")
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(num_cpus=args.num_cpus, include_dashboard=False, log_to_driver=False)
    try:
        job = AuditJob(audit_args=audit_args, binary=args.bin, task_timeout_s=args.task_timeout_s, max_retries=args.max_retries, cpus_per_task=args.cpus_per_task,
                       kill_one_worker_marker=args.kill_one_worker_for_test, progress=not args.no_progress)
        return run(job)
    finally:
        ray.shutdown()


if __name__ == "__main__":
    sys.exit(main())

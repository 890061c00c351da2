"""Jobs of several ``depthbench`` commands run a few at a time (``demo``, ``diagnose scale``).

A job is one ``depthbench`` command line with the jobs it must wait for. :func:`run_jobs` starts
every job whose predecessors are done as soon as a slot is free, the job with the longest
expected chain of work behind it first, so that no core waits at a stage boundary while another
still renders or trains. What is complete is not redone; an interrupted run starts over.

Each job runs in its own process on one thread. On POSIX the processes are forked from a job
server that has imported torch and depthbench once, which saves each job the several seconds
those imports cost (about 8 s for a training run); elsewhere each job is a fresh interpreter. Either
way a job sees exactly what ``depthbench ARGV`` would: its results do not depend on the order or
the company it runs in.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from pathlib import Path

__all__ = ["Job", "pending_run", "run_dir_of", "run_jobs", "ladder_jobs", "critical_path"]

#: Environment of every job: one thread per process (on a small machine several processes of one
#: thread each finish sooner than one process using every core).
JOB_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: What the job server imports before it forks jobs (torch's optimisers import ``torch._dynamo``,
#: about 4 s, on first use).
PRELOAD = ("torch", "torch._dynamo", "torch.optim", "depthbench.cli.main", "depthbench.methods.selftune",
           "depthbench.methods.monodepth2", "depthbench.methods.sparse_completion", "depthbench.methods.vi_depth_ga",
           "depthbench.methods.teacher_median", "depthbench.datasets.format", "depthbench.metrics.evaluate",
           "depthbench.synthetic.native", "depthbench.cli.jobs")


@dataclasses.dataclass(frozen=True)
class Job:
    """One command of a job graph.

    Attributes:
        label: unique name, printed with the job's status.
        argv: the ``depthbench`` arguments.
        after: labels of the jobs that must complete first.
        cost: expected seconds on one core; orders the ready jobs, changes no result.
    """

    label: str
    argv: tuple[str, ...]
    after: tuple[str, ...] = ()
    cost: float = 1.0


def run_dir_of(job: Job) -> Path:
    """The run directory of a ``depthbench run`` job (as that command plans it)."""
    from depthbench.cli.main import build_parser
    from depthbench.cli.run import plan

    return plan(build_parser().parse_args(list(job.argv)))[2]


def pending_run(job: Job, fresh: bool) -> Job | None:
    """The job as it must run: None if its run is complete (and not ``fresh``), with ``--force``
    if it is to be redone or was interrupted (its directory is that of 'depthbench run')."""
    from depthbench.core.io import partial_name

    run_dir = run_dir_of(job)
    if (run_dir / "summary.json").exists() and not fresh:
        return None
    if fresh or run_dir.exists() or partial_name(run_dir).exists():
        return dataclasses.replace(job, argv=(*job.argv, "--force"))
    return job


def critical_path(jobs: list[Job]) -> dict[str, float]:
    """Per job, its cost plus the longest chain of costs of the jobs that wait for it (the
    classic list-scheduling priority). Predecessors outside ``jobs`` count as done.

    Raises:
        ConfigError: a label used twice, or a cycle.
    """
    from depthbench.core.errors import ConfigError

    by_label = {}
    for job in jobs:
        if job.label in by_label:
            raise ConfigError(f"job {job.label!r} is listed twice")
        by_label[job.label] = job
    children: dict[str, list[str]] = {label: [] for label in by_label}
    for job in jobs:
        for dep in job.after:
            if dep in children:
                children[dep].append(job.label)
    level: dict[str, float] = {}
    visiting: set[str] = set()

    def visit(label: str) -> float:
        if label in level:
            return level[label]
        if label in visiting:
            raise ConfigError(f"the jobs wait for each other in a cycle through {label!r}")
        visiting.add(label)
        level[label] = by_label[label].cost + max((visit(c) for c in children[label]), default=0.0)
        visiting.discard(label)
        return level[label]

    for label in by_label:
        visit(label)
    return level


def run_jobs(jobs: list[Job], parallel: int, *, log_dir: str | os.PathLike | None = None,
             fork: bool | None = None) -> dict[str, float]:
    """Run a job graph, at most ``parallel`` jobs at a time; print one line per finished job.

    Args:
        jobs: the jobs; ``after`` labels that are not in ``jobs`` count as done.
        parallel: slots (>= 1).
        log_dir: where each job's output goes as ``<label>.log`` (default: a temporary folder,
            removed at the end).
        fork: fork the jobs from a preloaded server (default: where the platform has one).
    Returns:
        Per label, the job's wall time in seconds.
    Raises:
        DepthbenchError: a job failed (its last error line); the jobs running then are finished
            first, none is started after it.
    """
    import tempfile
    import time

    from depthbench.core.errors import DepthbenchError

    priority = critical_path(jobs)
    labels = {job.label for job in jobs}
    waiting = sorted(jobs, key=lambda j: -priority[j.label])
    done: set[str] = set()
    running: dict[str, tuple[Job, object, float, Path]] = {}
    seconds: dict[str, float] = {}
    failures: list[tuple[str, str]] = []
    use_fork = _can_fork() if fork is None else fork
    tmp = None
    if log_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="depthbench-jobs-")
        log_dir = tmp.name
    log_dir = Path(log_dir)
    log_dir.mkdir(parents=True, exist_ok=True)
    starter = _Forked() if use_fork else _Spawned()
    count = 0
    try:
        while waiting or running:
            if not failures:
                ready = [j for j in waiting if all(d in done or d not in labels for d in j.after)]
                for job in ready[:max(1, parallel) - len(running)]:
                    waiting.remove(job)
                    log = log_dir / (_safe(job.label) + ".log")
                    running[job.label] = (job, starter.start(list(job.argv), log), time.perf_counter(), log)
            elif not running:
                break
            label, code = starter.wait_any({k: v[1] for k, v in running.items()})
            job, _, t0, log = running.pop(label)
            seconds[label] = time.perf_counter() - t0
            count += 1
            lines = log.read_text(errors="replace").strip().splitlines() if log.exists() else []
            status = "ok" if code == 0 else f"FAILED (exit {code})"
            last = (lines or [""])[-1]
            print(f"  [{count}/{len(jobs)}] {label}: {status} in {seconds[label]:.0f} s  {last[:110]}", flush=True)
            if code == 0:
                done.add(label)
            else:
                # the CLI's one-line error ("depthbench CMD: error: ..."), else the output's last line
                errors = [line for line in lines if ": error: " in line] or lines or [f"exit {code}"]
                failures.append((label, errors[-1]))
    finally:
        starter.close()
        if tmp is not None:
            tmp.cleanup()
    if failures:
        label, line = failures[0]
        raise DepthbenchError(f"job '{label}' failed: {line.strip()}")
    return seconds


def _safe(label: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.=" else "_" for c in label)


def _can_fork() -> bool:
    return hasattr(os, "fork") and sys.platform != "win32"


class _Spawned:
    """Each job a fresh ``python -m depthbench.cli.main`` process."""

    def start(self, argv: list[str], log: Path):
        import subprocess

        with open(log, "wb") as fh:
            return subprocess.Popen([sys.executable, "-m", "depthbench.cli.main", *argv],
                                    env=dict(os.environ, **JOB_ENV), stdout=fh, stderr=subprocess.STDOUT)

    def wait_any(self, procs: dict) -> tuple[str, int]:
        import time

        while True:
            for label, proc in procs.items():
                code = proc.poll()
                if code is not None:
                    return label, code
            time.sleep(0.05)

    def close(self) -> None:
        pass


class _Forked:
    """Each job a process forked from a job server (:func:`_serve`) that imported :data:`PRELOAD`
    once; the server is a fresh interpreter with :data:`JOB_ENV`, talking JSON lines on its
    standard input and output."""

    def __init__(self):
        import subprocess

        self.server = subprocess.Popen([sys.executable, "-c", "from depthbench.cli.jobs import _serve; _serve()"],
                                       env=dict(os.environ, **JOB_ENV), stdin=subprocess.PIPE,
                                       stdout=subprocess.PIPE, text=True, bufsize=1)
        self.next_id = 0

    def start(self, argv: list[str], log: Path):
        import json

        self.next_id += 1
        self.server.stdin.write(json.dumps({"id": self.next_id, "argv": argv, "log": str(log)}) + "\n")
        self.server.stdin.flush()
        return self.next_id

    def wait_any(self, procs: dict) -> tuple[str, int]:
        import json

        by_id = {job_id: label for label, job_id in procs.items()}
        while True:
            line = self.server.stdout.readline()
            if not line:
                # the server died: every running job is lost
                return next(iter(by_id.values())), 1
            msg = json.loads(line)
            if msg["id"] in by_id:
                return by_id[msg["id"]], int(msg["code"])

    def close(self) -> None:
        if self.server.poll() is None:
            self.server.stdin.close()
            self.server.wait()


def _serve() -> None:
    """The job server: import :data:`PRELOAD`, then fork one child per request line
    ``{"id", "argv", "log"}`` and answer ``{"id", "code"}`` when it exits; stop at end of input."""
    import importlib
    import json
    import select

    for name in PRELOAD:
        importlib.import_module(name)
    children: dict[int, int] = {}
    pending = b""
    open_input = True

    def answer(pid: int, status: int) -> None:
        sys.stdout.write(json.dumps({"id": children.pop(pid), "code": os.waitstatus_to_exitcode(status)}) + "\n")
        sys.stdout.flush()

    while open_input or children:
        if open_input and select.select([0], [], [], 0.05)[0]:
            data = os.read(0, 1 << 16)
            open_input = bool(data)
            pending += data
            *lines, pending = pending.split(b"\n")
            for line in lines:
                msg = json.loads(line)
                sys.stdout.flush()
                pid = os.fork()
                if pid == 0:
                    _forked_job(msg["argv"], msg["log"])
                children[pid] = msg["id"]
        elif not open_input:
            answer(*os.wait())
        for pid in list(children):
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                answer(done, status)


def _forked_job(argv: list[str], log: str) -> None:
    """Body of a forked job: its output into ``log``, its exit code that of ``depthbench ARGV``."""
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)
    os.close(null)
    sys.stdin = open(os.devnull)  # noqa: SIM115 - the child ends with os._exit
    sys.stdout = os.fdopen(1, "w", buffering=1)
    sys.stderr = os.fdopen(2, "w", buffering=1)
    code = 1
    try:
        from depthbench.cli.main import main

        code = main(argv)
    except SystemExit as exc:  # argparse
        code = 0 if exc.code is None else exc.code if isinstance(exc.code, int) else 1
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(int(code))


def ladder_jobs(dataset: str, data_args: list[str], common: list[str], *, rungs: list[str] | None = None,
                references: bool = True, after: tuple[str, ...] = ()) -> list[Job]:
    """The ``run`` jobs of the scale-recovery ladder on one dataset (Table V).

    Args:
        data_args: ``--dataset`` and ``--set`` options of the data.
        common: ``--preset``, ``--runs`` ... options of every run.
        rungs: the rungs to run (default all, see :data:`depthbench.methods.ladder.RUNGS`, but B
            where ``data_args`` set ``data.pose_source=gt``: it would repeat A).
        references: also SelfTune ``full`` (rung D with the release teacher) and Monodepth2 (the
            reference line of the figure).
        after: labels of the jobs that prepare the data.
    """
    from depthbench.core.errors import ConfigError
    from depthbench.methods.ladder import RUNGS

    chosen = list(RUNGS) if not rungs else rungs
    unknown = [r for r in chosen if r not in RUNGS]
    if unknown:
        raise ConfigError(f"unknown ladder rung(s) {', '.join(unknown)}; known: {', '.join(RUNGS)}")
    if "data.pose_source=gt" in data_args and not rungs:
        # rung B is rung A with the data's VIO poses: where the runs are told to use GT poses (data
        # without VIO, e.g. ScanNet) it would be rung A again
        chosen = [r for r in chosen if r != "B"]
    jobs = [Job(f"ladder {rung} {dataset}", ("run", "selftune", "--ablation", RUNGS[rung][0], *data_args, *common),
                after, run_cost("selftune", dataset)) for rung in chosen]
    if references:
        jobs += [Job(f"selftune full {dataset}", ("run", "selftune", *data_args, *common), after,
                     run_cost("selftune", dataset)),
                 Job(f"monodepth2 {dataset}", ("run", "monodepth2", *data_args, *common), after,
                     run_cost("monodepth2", dataset))]
    return jobs


#: Expected seconds of one ``cpu``-preset run on one core of the demo's data (measured), for the
#: order of the jobs only; methods that train less are cheap, EuRoC (two training sequences)
#: trains three times as many steps as the others.
_RUN_COST_S = {"monodepth2": 110.0, "selftune": 45.0, "sparse-completion": 40.0}


def run_cost(method: str, dataset: str) -> float:
    """Expected seconds of a ``cpu``-preset run (:data:`_RUN_COST_S`; 12 s for the training-free)."""
    cost = _RUN_COST_S.get(method, 12.0)
    return cost * (2.2 if dataset == "euroc" and method in _RUN_COST_S else 1.0)

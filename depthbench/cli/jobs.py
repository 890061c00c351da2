"""Jobs of several ``depthbench`` commands run as subprocesses, a few at a time (``demo``,
``diagnose scale``): what is complete is not redone, an interrupted run starts over."""

from __future__ import annotations

__all__ = ["pending_run", "run_stage", "ladder_jobs"]


def pending_run(job: tuple[str, list[str]], fresh: bool) -> tuple[str, list[str]] | None:
    """The job as it must run: None if its run is complete (and not ``fresh``), with ``--force``
    if it is to be redone or was interrupted (its directory is that of 'depthbench run')."""
    from depthbench.cli.main import build_parser
    from depthbench.cli.run import plan
    from depthbench.core.io import partial_name

    label, argv = job
    _, _, run_dir, _ = plan(build_parser().parse_args(argv))
    if (run_dir / "summary.json").exists() and not fresh:
        return None
    if fresh or run_dir.exists() or partial_name(run_dir).exists():
        return label, [*argv, "--force"]
    return job


def run_stage(label: str, jobs: list[tuple[str, list[str]]], parallel: int) -> float:
    import os
    import subprocess
    import sys
    import time
    from concurrent.futures import ThreadPoolExecutor

    from depthbench.core.errors import DepthbenchError

    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    start = time.perf_counter()
    print(f"[{label}] {len(jobs)} job(s)", flush=True)

    def one(job):
        name, argv = job
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "depthbench.cli.main", *argv], env=env,
                              capture_output=True, text=True)
        return name, proc, time.perf_counter() - t0

    failures = []
    with ThreadPoolExecutor(max(1, parallel)) as pool:
        for k, (name, proc, seconds) in enumerate(pool.map(one, jobs), start=1):
            status = "ok" if proc.returncode == 0 else f"FAILED (exit {proc.returncode})"
            last = (proc.stdout.strip().splitlines() or [""])[-1]
            print(f"  [{k}/{len(jobs)}] {name}: {status} in {seconds:.0f} s  {last[:110]}", flush=True)
            if proc.returncode != 0:
                failures.append((name, proc.stderr.strip().splitlines()[-1:] or [""]))
    if failures:
        name, err = failures[0]
        raise DepthbenchError(f"demo step '{name}' failed: {err[0]}")
    return time.perf_counter() - start



def ladder_jobs(dataset: str, data_args: list[str], common: list[str], *, rungs: list[str] | None = None,
                references: bool = True) -> list[tuple[str, list[str]]]:
    """The ``run`` jobs of the scale-recovery ladder on one dataset (Table V).

    Args:
        data_args: ``--dataset`` and ``--set`` options of the data.
        common: ``--preset``, ``--runs`` ... options of every run.
        rungs: the rungs to run (default all, see :data:`depthbench.methods.ladder.RUNGS`).
        references: also SelfTune ``full`` (rung D with the release teacher) and Monodepth2 (the
            reference line of the figure).
    """
    from depthbench.core.errors import ConfigError
    from depthbench.methods.ladder import RUNGS

    chosen = list(RUNGS) if not rungs else rungs
    unknown = [r for r in chosen if r not in RUNGS]
    if unknown:
        raise ConfigError(f"unknown ladder rung(s) {', '.join(unknown)}; known: {', '.join(RUNGS)}")
    jobs = [(f"ladder {rung} {dataset}", ["run", "selftune", "--ablation", RUNGS[rung][0], *data_args, *common])
            for rung in chosen]
    if references:
        jobs += [(f"selftune full {dataset}", ["run", "selftune", *data_args, *common]),
                 (f"monodepth2 {dataset}", ["run", "monodepth2", *data_args, *common])]
    return jobs

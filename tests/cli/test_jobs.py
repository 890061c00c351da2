"""The job graph runner of ``demo`` and ``diagnose``: priorities, waiting, failures, forked jobs."""

from __future__ import annotations

import pytest

from depthbench.cli.jobs import Job, critical_path, run_jobs
from depthbench.core.errors import ConfigError, DepthbenchError


def test_critical_path_is_the_longest_chain_behind_each_job():
    jobs = [Job("a", ("list",), cost=1.0), Job("b", ("list",), ("a",), 2.0), Job("c", ("list",), ("b",), 3.0),
            Job("d", ("list",), cost=5.0), Job("e", ("list",), ("a", "outside"), 0.5)]
    assert critical_path(jobs) == {"a": 6.0, "b": 5.0, "c": 3.0, "d": 5.0, "e": 0.5}
    with pytest.raises(ConfigError, match="cycle"):
        critical_path([Job("x", ("list",), ("y",)), Job("y", ("list",), ("x",))])
    with pytest.raises(ConfigError, match="twice"):
        critical_path([Job("x", ("list",)), Job("x", ("list",))])


@pytest.mark.parametrize("fork", [True, False])
def test_jobs_wait_for_their_predecessors_and_longest_work_goes_first(tmp_path, capsys, fork):
    jobs = [Job("second", ("list",), ("first",), 1.0), Job("first", ("list",), cost=1.0),
            Job("big", ("list",), cost=10.0)]
    seconds = run_jobs(jobs, 1, log_dir=tmp_path, fork=fork)
    assert set(seconds) == {"first", "second", "big"} and all(s > 0 for s in seconds.values())
    lines = [line.split(":")[0].split("] ")[1] for line in capsys.readouterr().out.splitlines()]
    assert lines == ["big", "first", "second"]  # one slot: the longest first, then the chain in order
    log = (tmp_path / "big.log").read_text()
    assert "selftune" in log and "euroc" in log  # the job's own output is kept


def test_the_job_server_runs_jobs_side_by_side(tmp_path, capsys):
    # two requests reach the server at once: both are forked, and each answer names its job
    jobs = [Job(f"job {k}", ("list",), cost=float(k)) for k in range(4)]
    seconds = run_jobs(jobs, 2, log_dir=tmp_path, fork=True)
    assert sorted(seconds) == [f"job {k}" for k in range(4)]
    assert capsys.readouterr().out.count(": ok in") == 4
    assert all("datasets:" in (tmp_path / f"job_{k}.log").read_text() for k in range(4))


@pytest.mark.parametrize("fork", [True, False])
def test_a_failed_job_stops_its_dependents_and_names_its_error(tmp_path, capsys, fork):
    missing = tmp_path / "missing.h5"
    jobs = [Job("bad", ("validate", str(missing)), cost=2.0), Job("after bad", ("list",), ("bad",)),
            Job("other", ("list",), cost=1.0)]
    with pytest.raises(DepthbenchError, match=r"job 'bad' failed: .*missing\.h5: no such file"):
        run_jobs(jobs, 1, log_dir=tmp_path / "logs", fork=fork)
    out = capsys.readouterr().out
    assert "bad: FAILED (exit 2)" in out and "after bad" not in out and "other" not in out  # nothing started after


def test_diagnose_runs_its_rungs_through_the_job_runner(synthetic_root, tmp_path, capsys):
    from depthbench.cli.main import main

    argv = ["diagnose", "scale", "--dataset", "synthetic", "--set", f"data.root={synthetic_root}", "--rungs", "A",
            "--no-references", "--preset", "tiny", "--runs", str(tmp_path / "runs"), "--jobs", "1"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "[ladder] 1 job(s)" in out and "ladder A synthetic: ok" in out
    row = next(line for line in out.splitlines() if line.startswith("| Synthetic | A |"))
    assert "frozen oracle:sigma=0" in row  # Table V printed from the run the job wrote
    assert main(argv) == 0  # complete: reused, not redone
    assert "every run of the ladder is complete" in capsys.readouterr().out


def test_a_forked_run_writes_what_a_fresh_interpreter_writes(synthetic_root, tiny_checkpoint, tmp_path):
    # the job server's children must not inherit anything that changes a result
    import filecmp
    import json

    def argv(runs):
        return ("run", "selftune", "--preset", "tiny", "--dataset", "synthetic", "--set", f"data.root={synthetic_root}",
                "--set", f"student.checkpoint={tiny_checkpoint}", "--set", f"teacher.checkpoint={tiny_checkpoint}",
                "--set", "loop.epochs=1", "--runs", str(runs), "--no-progress")

    for fork in (True, False):
        run_jobs([Job("run", argv(tmp_path / f"fork{fork}"))], 1, log_dir=tmp_path / f"logs{fork}", fork=fork)
    (forked,), (fresh,) = ((tmp_path / f"fork{f}").iterdir() for f in (True, False))
    for name in ("frames.csv", "curves.csv", "depth_bins.csv"):
        assert filecmp.cmp(forked / name, fresh / name, shallow=False), name
    a, b = (json.loads((d / "summary.json").read_text())["evaluations"] for d in (forked, fresh))
    assert a == b and a["none"]["metrics"]["abs_rel"]["mean"] > 0

"""The shared training loop under torchrun: DistributedDataParallel with gloo on two CPU processes."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

from depthbench.core.runs import read_run


def test_selftune_trains_under_torchrun_with_two_cpu_processes(synthetic_root, tiny_checkpoint, tmp_path):
    run_dir = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "depthbench.cli.main", "run", "selftune", "--preset", "tiny", "--dataset", "synthetic",
           "--set", f"data.root={synthetic_root}", "--set", f"student.checkpoint={tiny_checkpoint}",
           "--set", f"teacher.checkpoint={tiny_checkpoint}", "--run-dir", str(run_dir), "--no-progress"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["world_size"] == 2
    run = read_run(run_dir)
    assert math.isfinite(run.mean("abs_rel", "none"))
    # 8 snippets split over 2 ranks, batch 2: 2 steps per epoch and rank, 2 epochs
    assert list(run.curves()["step"]) == [0, 1, 2, 3]


def test_a_nan_on_one_rank_is_skipped_by_every_rank(tmp_path):
    """Without the all-reduced flag, rank 1 skips backward while rank 0 waits in its all-reduce."""
    script = os.path.join(os.path.dirname(__file__), "ddp_nan_task.py")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", script,
           str(tmp_path)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, OMP_NUM_THREADS="1"),
                          timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    # 16 samples, 2 ranks, batch 2: 4 steps per rank; step 1 is skipped by both
    assert [(r["steps"], r["skipped"]) for r in ranks] == [(4, 1), (4, 1)]
    assert [r["module_back"] for r in ranks] == [True, True]  # the DDP wrappers did not outlive fit
    assert ranks[0]["params"] == ranks[1]["params"]  # the replicas never diverged

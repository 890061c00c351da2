"""The demo's plan: the VIO points imported from the VINS bags, the sparse baselines on every dataset."""

from __future__ import annotations

import argparse

from depthbench.cli import demo


def _plan(tmp_path, quick=False):
    return [{j.label: list(j.argv) for j in stage}
            for stage in demo._jobs(argparse.Namespace(frames=None, quick=quick, fresh=False), tmp_path)]


def test_prepare_imports_vins_trajectory_and_points(tmp_path):
    _, prepare, _ = _plan(tmp_path)
    jobs = prepare
    for name in ("euroc", "openloris"):
        argv = jobs[f"prepare {name}"]
        poses = argv[argv.index("--poses") + 1]
        sparse = argv[argv.index("--sparse") + 1]
        assert poses == f"{tmp_path}/native/{name}/{{sequence}}/vins_result_no_loop.csv:vins"
        assert sparse == f"{tmp_path}/native/{name}/{{sequence}}/vins_estimator.bag@/vins_estimator/keyframe_point:vins"
        assert argv[argv.index("--sparse-poses") + 1] == "vins"  # OpenLORIS also has gt and odom
    assert "--sparse" not in jobs["prepare scannet"]  # ScanNet keeps gt-sample-100


def test_sparse_baselines_run_on_every_dataset_with_their_source(tmp_path):
    _, _, methods = _plan(tmp_path)
    jobs = methods
    for name, source in (("euroc", "vins"), ("openloris", "vins"), ("scannet", "gt-sample-100")):
        for method in ("vi-depth-ga", "sparse-completion"):
            argv = jobs[f"{method} {name}"]
            assert argv[:2] == ["run", method] and f"data.sparse_source={source}" in argv
    assert not any("data.sparse_source" in a for a in jobs["monodepth2 euroc"])
    quick = _plan(tmp_path, quick=True)[2]
    assert "vi-depth-ga euroc" in quick and "sparse-completion euroc" not in quick


def test_prepared_needs_the_sparse_source(small_sequence, tmp_path):
    assert demo._prepared(small_sequence, "vio-sim") is True
    assert demo._prepared(small_sequence, "vins") is False
    assert demo._prepared(tmp_path / "missing.h5", "vins") is False


def test_the_demo_runs_the_ladder_on_every_dataset_and_diagnose_names_bad_rungs(tmp_path):
    import pytest

    from depthbench.cli.jobs import ladder_jobs
    from depthbench.core.errors import ConfigError
    from depthbench.methods.ladder import RUNGS

    jobs = _plan(tmp_path)[2]
    for name in ("euroc", "openloris", "scannet"):
        for rung, (ablation, _, _) in RUNGS.items():
            if (rung, name) == ("B", "scannet"):
                # no VIO: the runs use GT poses, and rung B (the data's VIO poses) would repeat A
                assert "ladder B scannet" not in jobs
                continue
            argv = jobs[f"ladder {rung} {name}"]
            assert argv[:4] == ["run", "selftune", "--ablation", ablation] and "cpu" in argv
    assert jobs["ladder A scannet"].count("data.pose_source=gt") == 1  # ScanNet has no VIO
    assert sum(label.startswith("ladder ") for label in jobs) == 3 * len(RUNGS) - 1
    explicit = [job.label for job in ladder_jobs("scannet", ["--set", "data.pose_source=gt"], [], rungs=["B"])]
    assert explicit[0] == "ladder B scannet"  # asked for by name, it runs
    quick = _plan(tmp_path, quick=True)[2]
    assert not any(label.startswith("ladder") for label in quick)
    refs = [job.label for job in ladder_jobs("euroc", ["--dataset", "euroc"], [], rungs=["A"])]
    assert refs == ["ladder A euroc", "selftune full euroc", "monodepth2 euroc"]
    with pytest.raises(ConfigError, match="unknown ladder rung"):
        ladder_jobs("euroc", [], [], rungs=["E"])

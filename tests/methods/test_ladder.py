"""The scale-recovery ladder: rung A (frozen oracle student, GT poses) learns the metric scale.

This is the check, on every CI run, that SelfTune's metric head recovers metric scale from the
photometric loss where the structure and the poses are perfect.
"""

from __future__ import annotations

import json

import pytest

from depthbench.core.runs import read_run
from depthbench.methods.base import build_config
from depthbench.methods.ladder import LADDER_ABLATIONS, RUNGS, pose_scale_vs_gt, rung_of
from depthbench.methods.selftune import ABLATIONS, SelfTune


@pytest.fixture(scope="module")
def flight_root(tmp_path_factory):
    """The EuRoC-like paper split, 120 frames (6 s of flight) per sequence at 64 x 96: enough
    parallax for the photometric loss to pin the scale (the 8-frame tiny preset barely moves)."""
    from depthbench.cli.main import main

    root = tmp_path_factory.mktemp("flight")
    code = main(["prepare", "synthetic", "--out", str(root), "--preset", "tiny", "--frames", "120", "--size",
                 "64x96", "--sequences", "V1_01_easy", "V1_02_medium", "V2_01_easy", "--no-progress"])
    assert code == 0
    return root


def test_rungs_are_selftune_ablations():
    assert set(LADDER_ABLATIONS) <= set(ABLATIONS)
    assert [rung_of(RUNGS[r][0]) for r in RUNGS] == list(RUNGS)
    assert rung_of("full") is None
    assert "data.pose_source=gt" in LADDER_ABLATIONS["ladder-A"]
    assert "teacher.network=oracle:sigma=0.1" in LADDER_ABLATIONS["ladder-D-oracle0.1"]


def test_rung_a_recovers_the_metric_scale_within_two_percent(flight_root, tmp_path):
    cfg = build_config(SelfTune, preset="tiny", ablation="ladder-A", overrides=[
        "data.dataset=synthetic", f"data.root={flight_root}", "data.frame_step=3", "data.max_train_frames=32",
        "data.eval_stride=6", "loop.epochs=4"])
    assert cfg.student.freeze and cfg.student.network == "oracle:sigma=0" and cfg.data.pose_source == "gt"
    run_dir = tmp_path / "rung_a"
    SelfTune().run(cfg, run_dir, progress=False)
    run = read_run(run_dir)
    ratio = run.evaluation("median")["scale"]
    assert abs(ratio["median"] - 1.0) < 0.02, ratio
    assert ratio["std"] <= 0.02, ratio
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["ladder"] == "A" and summary["oracle"] == {"student": "oracle:sigma=0"}
    assert summary["student_frozen"] is True and summary["pose_source_is_gt"] is True
    # the data's own limit: the photometric optimum over scales of GT depth is at the true scale
    assert abs(summary["scale_limit"]["ratio_limit"] - 1.0) < 0.02
    assert summary["scale_limit"]["at_grid_edge"] is None
    assert summary["scale_limit"]["sharpness"] > 1.0
    assert summary["prediction_range"]["warning"] is False
    assert summary["head_search"]["evaluations"] > 40


def test_pose_scale_is_the_simulated_vio_scale(flight_root):
    from depthbench.datasets.format import Sequence

    path = flight_root / "synthetic" / "V2_01_easy.h5"
    result = pose_scale_vs_gt([path], "vio-sim")
    assert pose_scale_vs_gt([path], "gt") is None
    described = Sequence(path).pose_info("vio-sim")["description"]
    error = float(described.split("scale error ")[1].split("%")[0]) / 100
    # the simulated drift adds to the scale error over 10-frame steps: about a percent here
    assert abs(result["scale"] - (1 + error)) < 0.02, (result, described)
    assert result["step_frames"] == 10

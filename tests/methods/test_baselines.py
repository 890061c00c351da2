"""The baselines: golden checks of their pieces and tiny end-to-end runs."""

from __future__ import annotations

import json
import math

import pytest
import torch

from depthbench.core.runs import read_run
from depthbench.methods.base import build_config
from depthbench.methods.monodepth2 import Monodepth2
from depthbench.methods.sparse_completion import SparseCompletion, SparseConv
from depthbench.methods.teacher_median import TeacherMedian
from depthbench.methods.vi_depth_ga import ViDepthGAConfig, ViDepthGlobalAlignment, global_alignment


def test_global_alignment_recovers_an_affine_inverse_depth_exactly():
    torch.manual_seed(0)
    depth = 1.0 + 4.0 * torch.rand(2, 1, 8, 12, dtype=torch.float64)
    inv_rel = (1.0 / depth - 0.05) / 0.3  # the teacher's inverse depth: scale 0.3, shift 0.05 off
    sparse = torch.zeros_like(depth)
    sparse[:, :, ::3, ::4] = depth[:, :, ::3, ::4]
    out, fitted = global_alignment(inv_rel, sparse, ViDepthGAConfig())
    assert fitted.all()
    torch.testing.assert_close(out.double(), depth[:, 0], rtol=1e-5, atol=1e-5)
    # too few points: left unaligned (s = 1, t = 0) and reported
    few = torch.zeros_like(depth)
    few[:, :, 0, 0] = depth[:, :, 0, 0]
    _, fitted = global_alignment(inv_rel, few, ViDepthGAConfig())
    assert not fitted.any()


def test_sparse_conv_is_invariant_to_sparsity():
    conv = SparseConv(1, 1, 3)
    with torch.no_grad():
        conv.conv.weight.fill_(1.0)
    x = torch.zeros(1, 1, 5, 5)
    mask = torch.zeros(1, 1, 5, 5)
    x[0, 0, 2, 2], mask[0, 0, 2, 2] = 3.0, 1.0
    x[0, 0, 2, 3], mask[0, 0, 2, 3] = 5.0, 1.0
    y, m = conv(x, mask)
    assert y[0, 0, 2, 2].item() == pytest.approx(4.0)  # mean of the two valid inputs, not their sum / 9
    assert y[0, 0, 0, 0].item() == 0.0 and m[0, 0, 0, 0].item() == 0.0 and m[0, 0, 1, 1].item() == 1.0


def _config(cls, root, ckpt=None, **kw):
    overrides = ["data.dataset=synthetic", f"data.root={root}"]
    if ckpt is not None:
        overrides.append(f"teacher.checkpoint={ckpt}")
        overrides.append("teacher.network=tiny")
        overrides.append("teacher.size=[64, 96]")
    return build_config(cls, preset="tiny", overrides=overrides + [f"{k}={v}" for k, v in kw.items()])


def test_teacher_median_scores_three_ways(synthetic_root, tiny_checkpoint, tmp_path):
    cfg = _config(TeacherMedian, synthetic_root, tiny_checkpoint)
    TeacherMedian().run(cfg, tmp_path / "run", progress=False)
    run = read_run(tmp_path / "run")
    assert run.primary_scaling == "median" and set(run.summary["evaluations"]) == {"median", "lsq-inv", "none"}
    # after per-frame median scaling the prediction's median equals the GT median by construction:
    # the per-frame ratio the protocol applied, times the raw prediction's median, is the GT median
    rows = [r for r in run.frame_metrics() if r["scaling"] == "median"]
    assert rows and all(math.isfinite(r["scale"]) and r["scale"] > 0 for r in rows)
    assert run.summary["teacher"] == "inverse-depth"


def test_vi_depth_ga_runs(synthetic_root, tiny_checkpoint, tmp_path):
    cfg = _config(ViDepthGlobalAlignment, synthetic_root, tiny_checkpoint)
    ViDepthGlobalAlignment().run(cfg, tmp_path / "run", progress=False)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["sparse_source"] == "vio-sim" and summary["alignment"]["frames"] == 8
    assert math.isfinite(read_run(tmp_path / "run").mean("abs_rel", "none"))


@pytest.mark.parametrize("cls", [Monodepth2, SparseCompletion])
def test_trained_baselines_run(synthetic_root, tmp_path, cls):
    cfg = _config(cls, synthetic_root)
    cls().run(cfg, tmp_path / "run", progress=False)
    run = read_run(tmp_path / "run")
    assert run.method == cls.name and run.summary["from_scratch"] is True
    for scaling in ("none", "median"):
        assert math.isfinite(run.mean("rmse", scaling))
    assert "photo" in run.curves()
    predict, _ = cls.load_predictor(tmp_path / "run")
    assert callable(predict)

"""SelfTune end to end with the tiny preset: run directory, finite metrics, resume, predict."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from depthbench.core.runs import read_run
from depthbench.methods.base import build_config
from depthbench.methods.selftune import SelfTune, _SelfTuneTask


def tiny_config(root, ckpt, *overrides, ablation="full"):
    return build_config(SelfTune, preset="tiny", ablation=ablation, overrides=[
        "data.dataset=synthetic", f"data.root={root}", f"student.checkpoint={ckpt}",
        f"teacher.checkpoint={ckpt}", *overrides])


def test_tiny_run_writes_a_run_directory_with_finite_metrics(synthetic_root, tiny_checkpoint, tmp_path):
    cfg = tiny_config(synthetic_root, tiny_checkpoint)
    run_dir = tmp_path / "run"
    SelfTune().run(cfg, run_dir, progress=False)
    run = read_run(run_dir)
    assert run.method == "selftune" and run.ablation == "full" and run.dataset == "synthetic"
    for scaling in ("none", "median"):
        ev = run.evaluation(scaling)
        assert ev["n_frames"] == 8  # every frame of the tiny V2_01_easy
        for metric in ("abs_rel", "rmse", "a1"):
            assert math.isfinite(ev["metrics"][metric]["mean"])
    # median scaling never scores worse than a wrong global scale allows: a1 in [0, 1]
    assert 0.0 <= run.mean("a1", "median") <= 1.0
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["losses"] == {"photo": True, "d": True, "c": True}
    assert summary["pose_source"] == "vio-sim" and summary["from_scratch"] is False
    from depthbench.methods.networks import build_network

    tiny = sum(p.numel() for p in build_network("tiny", output_activation="softplus").parameters())
    assert summary["trained_parameters"] == {"student": tiny, "head": 2} and summary["wall_s"] > 0
    curves = run.curves()
    assert {"photo", "distill", "consistency", "total"} <= set(curves)
    assert len(run.samples()) == 4 and (run_dir / "cloud" / "source.npz").exists()
    assert (run_dir / "config.yaml").read_text().startswith("ablation: full")


def test_a_frozen_student_counts_no_trained_parameters(synthetic_root, tiny_checkpoint, tmp_path):
    # rung C's set-up: only the head's two affine parameters are optimised
    cfg = tiny_config(synthetic_root, tiny_checkpoint, "student.freeze=true", "loop.epochs=1")
    SelfTune().run(cfg, tmp_path / "run", progress=False)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["trained_parameters"] == {"student": 0, "head": 2}


def test_ablation_switches_losses(synthetic_root, tiny_checkpoint, tmp_path):
    cfg = tiny_config(synthetic_root, tiny_checkpoint, ablation="photo-only")
    assert cfg.loss.w_c == 0 and cfg.loss.w_d == 0 and cfg.ablation == "photo-only"
    SelfTune().run(cfg, tmp_path / "run", progress=False)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["losses"] == {"photo": True, "d": False, "c": False}
    assert "distill" not in read_run(tmp_path / "run").curves()


def test_resume_after_interruption_gives_the_same_result(synthetic_root, tiny_checkpoint, tmp_path, monkeypatch):
    cfg = tiny_config(synthetic_root, tiny_checkpoint)
    SelfTune().run(cfg, tmp_path / "a", progress=False)
    original = _SelfTuneTask.training_step
    steps_per_epoch = 4  # 8 snippets, batch 2

    def crash(self, batch, step):
        if step == steps_per_epoch + 1:
            raise KeyboardInterrupt("simulated interruption in epoch 2")
        return original(self, batch, step)

    monkeypatch.setattr(_SelfTuneTask, "training_step", crash)
    with pytest.raises(KeyboardInterrupt):
        SelfTune().run(cfg, tmp_path / "b", progress=False)
    assert not (tmp_path / "b" / "summary.json").exists()
    monkeypatch.setattr(_SelfTuneTask, "training_step", original)
    SelfTune().run(cfg, tmp_path / "b", resume=True, progress=False)
    a, b = read_run(tmp_path / "a"), read_run(tmp_path / "b")
    for metric in ("abs_rel", "rmse", "a1"):
        assert a.mean(metric, "none") == b.mean(metric, "none")
    np.testing.assert_array_equal(a.curves()["total"], b.curves()["total"])


def test_predict_writes_npy_that_eval_reads_back(synthetic_root, tiny_checkpoint, tmp_path, capsys):
    from depthbench.cli.main import main
    from depthbench.datasets.format import Sequence

    cfg = tiny_config(synthetic_root, tiny_checkpoint)
    run_dir = tmp_path / "run"
    SelfTune().run(cfg, run_dir, progress=False)
    data = synthetic_root / "synthetic" / "V2_01_easy.h5"
    out = tmp_path / "pred"
    assert main(["predict", "--run", str(run_dir), "--data", str(data), "--out", str(out),
                 "--cloud", str(tmp_path / "cloud.ply")]) == 0
    seq = Sequence(data)
    files = sorted(out.glob("*.npy"))
    assert [f.name for f in files] == [f"{i:06d}.npy" for i in range(seq.num_frames)]
    assert np.load(files[0]).shape == (seq.height, seq.width)
    # predictions never leave [min_depth_m, max_depth_m] (the head clamps at inference)
    depth = np.stack([np.load(f) for f in files])
    assert depth.min() >= cfg.min_depth_m * (1 - 1e-6) and depth.max() <= cfg.max_depth_m * (1 + 1e-6)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["prediction_range"]["pixels"] == seq.num_frames * seq.height * seq.width
    assert summary["normalisation"]["head"] == "inverse-affine" and summary["head_search"]["evaluations"] > 40
    assert (tmp_path / "cloud.ply").read_bytes().startswith(b"ply\n")
    capsys.readouterr()
    assert main(["eval", "--data", str(data), "--pred", str(out), "--json"]) == 0
    scored = json.loads(capsys.readouterr().out)
    # the run scored the same predictions (at its working size; here the stored size) under "none"
    assert scored["n_frames"] == seq.num_frames
    assert scored["abs_rel"] == pytest.approx(read_run(run_dir).mean("abs_rel", "none"), rel=1e-3)


def test_the_caches_save_network_passes_and_change_no_byte(synthetic_root, tiny_checkpoint, tmp_path, monkeypatch):
    # loop.cache_mb keeps the training frames and the frozen networks' outputs; with it a run
    # passes fewer batches through them and writes the same files as one without it
    import torch

    from depthbench.methods import selftune

    served = []
    lookup = selftune.FrameCache.lookup

    def counted(self, keys):
        out = lookup(self, keys)
        served.append(out is not None)
        return out

    monkeypatch.setattr(selftune.FrameCache, "lookup", counted)
    for ablation, extra in (("full", ["norm.warmup_steps=0"]), ("ladder-C", [])):  # frozen teacher, frozen student
        written = {}
        for budget in (0, 64):
            served.clear()
            cfg = tiny_config(synthetic_root, tiny_checkpoint, "loop.epochs=3", f"loop.cache_mb={budget}", *extra,
                              ablation=ablation)
            run_dir = tmp_path / f"{ablation}{budget}"
            SelfTune().run(cfg, run_dir, progress=False)
            written[budget] = {name: (run_dir / name).read_bytes()
                               for name in ("frames.csv", "curves.csv", "depth_bins.csv")}
            assert len(served) > 0 and (sum(served) == 0 if budget == 0 else sum(served) >= len(served) // 3)
        assert written[0] == written[64], ablation
    # a data-loading worker keeps its frames for the whole run (persistent): the same bytes again
    cfg = tiny_config(synthetic_root, tiny_checkpoint, "loop.epochs=3", "loop.num_workers=1", ablation="ladder-C")
    SelfTune().run(cfg, tmp_path / "workers", progress=False)
    assert {name: (tmp_path / "workers" / name).read_bytes() for name in written[64]} == written[64]

    # the budget is kept, outputs come back as computed, a batch without frame indices is computed
    cache = selftune.FrameCache(1)  # 1 MiB
    keys = [(0, 4), (0, 5)]
    out = torch.rand(2, 1, 32, 48)
    cache.keep(keys, out)
    assert cache.nbytes == 2 * 32 * 48 * 4 and torch.equal(cache.lookup(keys), out)
    assert cache.lookup([(0, 4), (0, 6)]) is None and cache.lookup(None) is None
    cache.keep([(0, 9)], torch.rand(1, 1, 512, 640))  # 1.25 MiB: over the budget, not kept
    assert list(cache.kept) == keys
    assert selftune.FrameCache(0).lookup(keys) is None

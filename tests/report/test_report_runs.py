"""The run directory: writer -> reader round trips and validation messages."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from depthbench.core.errors import FormatError, ShapeError
from depthbench.core.runs import REQUIRED_METRICS, SCALING_NAMES, RunWriter, read_run, read_runs
from depthbench.metrics import EIGEN_METRICS, SCALING_MODES, EvalProtocol, evaluate


def _result(scaling="none"):
    gt = torch.tensor([[[1.0, 2.0], [3.0, 0.0]], [[2.0, 2.0], [2.0, 2.0]]], dtype=torch.float64)
    pred = gt * 1.5 + 0.1

    def batches():
        yield [4, 9], pred, gt

    return evaluate(batches, EvalProtocol(scaling=scaling), sequence="seq-a", keep_frames=[9])


def test_schema_constants_match_the_metrics_package():
    assert SCALING_NAMES == SCALING_MODES
    assert REQUIRED_METRICS == EIGEN_METRICS


def test_round_trip_of_a_real_evaluation(tmp_path):
    none, median = _result("none"), _result("median")
    with RunWriter(tmp_path / "r1") as w:
        w.write_config({"lr": 1e-4, "loss": {"w_d": 0.001}})
        w.write_evaluation(none)
        w.write_evaluation(median)
        for step in range(250):  # more than one buffered flush
            w.append_curve(step, photo=1.0 / (step + 1), distill=0.5)
        w.write_samples(9, image=np.zeros((2, 2, 3), np.uint8), gt_m=np.ones((2, 2)),
                        pred_m=median.samples[("seq-a", 9)], sequence="seq-a", scaling="median")
        w.write_summary(method="selftune", dataset="synthetic", seed=3, extra={"from_scratch": False})
    run = read_run(tmp_path / "r1")
    assert (run.method, run.ablation, run.dataset, run.seed, run.primary_scaling) == \
        ("selftune", "full", "synthetic", 3, "none")
    assert run.config == {"lr": 1e-4, "loss": {"w_d": 0.001}}
    assert run.mean("abs_rel") == none.summary["metrics"]["abs_rel"]["mean"]
    assert run.mean("abs_rel", "median") == median.summary["metrics"]["abs_rel"]["mean"]
    assert run.evaluation("median")["protocol"]["version"] == 1
    assert run.summary["versions"]["numpy"] == np.__version__
    rows = run.frame_metrics()
    assert [(r["scaling"], r["frame"]) for r in rows] == [("none", 4), ("none", 9), ("median", 4), ("median", 9)]
    assert rows[0]["abs_rel"] == float(none.frames["abs_rel"][0])  # bit-exact through the CSV
    curves = run.curves()
    assert curves["step"].tolist() == list(range(250)) and curves["photo"][3] == 0.25
    bins = run.bins("median")
    assert sum(b["n_pixels"] for b in bins) == 7
    (sample,) = run.samples()
    assert (sample.sequence, sample.frame, sample.scaling) == ("seq-a", 9, "median")
    np.testing.assert_allclose(sample.pred_m, 2.0, rtol=1e-6)


def test_rewriting_a_scaling_replaces_its_rows(tmp_path):
    w = RunWriter(tmp_path / "r")
    w.write_evaluation(_result("none"))
    w.write_evaluation(_result("none"))
    assert len(read_rows := (tmp_path / "r" / "frames.csv").read_text().splitlines()) == 3, read_rows


def test_point_cloud_files(tmp_path):
    w = RunWriter(tmp_path / "r")
    w.write_point_cloud_source(np.ones((2, 3, 4)), np.stack([np.eye(4)] * 2), np.eye(3), frames=[5, 6])
    w.write_summary(method="m", dataset="d", evaluations={"none": _result().summary})
    src = read_run(tmp_path / "r").point_cloud()
    assert src.depth_m.shape == (2, 3, 4) and src.frames.tolist() == [5, 6] and src.points_xyz is None
    with pytest.raises(ShapeError, match="T_world_cam"):
        w.write_point_cloud_source(np.ones((2, 3, 4)), np.eye(4), np.eye(3))


def test_validation_names_the_field(tmp_path):
    w = RunWriter(tmp_path / "r")
    ev = _result().summary
    del ev["metrics"]["rmse"]
    with pytest.raises(FormatError, match="evaluations.none.metrics.rmse"):
        w.write_summary(method="m", dataset="d", evaluations={"none": ev})
    with pytest.raises(FormatError, match="primary_scaling"):
        w.write_summary(method="m", dataset="d", evaluations={"none": _result().summary}, primary_scaling="median")
    with pytest.raises(FormatError, match="evaluations"):
        w.write_summary(method="m", dataset="d", evaluations={})
    assert not (tmp_path / "r" / "summary.json").exists()  # nothing half-valid written
    w.write_summary(method="m", dataset="d", evaluations={"none": _result().summary})
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    s["schema_version"] = 2
    (tmp_path / "r" / "summary.json").write_text(json.dumps(s))
    with pytest.raises(FormatError, match="schema_version"):
        read_run(tmp_path / "r")


def test_read_runs_skips_unfinished(tmp_path):
    RunWriter(tmp_path / "a").write_summary(method="m", dataset="d", evaluations={"none": _result().summary})
    RunWriter(tmp_path / "b").write_config({"x": 1})
    runs, incomplete = read_runs(tmp_path)
    assert [r.run_id for r in runs] == ["a"] and [p.name for p in incomplete] == ["b"]

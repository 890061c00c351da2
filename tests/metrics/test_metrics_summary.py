"""Summaries: frame means, deterministic bootstrap intervals, scale statistics, the JSON shape."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from depthbench.metrics import EIGEN_METRICS, EvalProtocol, bootstrap_ci, combine_results, evaluate


def test_bootstrap_is_deterministic_and_brackets_the_mean():
    rng = np.random.default_rng(5)
    values = rng.normal(1.0, 0.3, (200, 2))
    a = bootstrap_ci(values)
    b = bootstrap_ci(values)
    assert np.array_equal(a, b)
    mean = values.mean(0)
    assert np.all(a[:, 0] < mean) and np.all(mean < a[:, 1])
    # the interval half-width is close to 1.96 standard errors
    se = values.std(0) / np.sqrt(len(values))
    np.testing.assert_allclose((a[:, 1] - a[:, 0]) / 2, 1.96 * se, rtol=0.15)


def test_bootstrap_single_frame_is_degenerate():
    assert bootstrap_ci(np.array([[0.25]])).tolist() == [[0.25, 0.25]]


def _batches(n=4):
    gt = torch.full((n, 3, 3), 2.0)
    gt[0] = 0.0  # frame 0 has no GT
    pred = torch.stack([torch.full((3, 3), 2.0 * (1 + 0.5 * i)) for i in range(n)])

    def gen():
        yield list(range(n)), pred, gt

    return gen


def test_frames_without_gt_left_out_of_means():
    res = evaluate(_batches(), EvalProtocol(), sequence="s", bin_edges_m=[0, 1, 2, 3])
    s = res.summary
    assert s["n_frames"] == 3 and s["n_frames_without_gt"] == 1
    # frames 1..3: pred 3, 4, 5 m against 2 m -> abs_rel 0.5, 1.0, 1.5
    assert s["metrics"]["abs_rel"]["mean"] == pytest.approx(1.0, abs=1e-12)
    assert s["protocol"]["version"] == 1 and s["scaling"] == "none"
    rows = res.frame_rows()
    assert [r["frame"] for r in rows] == [0, 1, 2, 3] and rows[0]["n_valid"] == 0
    bins = res.bin_rows()
    assert [b["n_pixels"] for b in bins] == [0, 0, 27]
    assert bins[2]["abs_rel"] == pytest.approx(1.0, abs=1e-12)


def test_json_has_the_documented_keys():
    out = evaluate(_batches(), EvalProtocol(scaling="median"), bin_edges_m=None).to_json()
    for k in (*EIGEN_METRICS, "n_frames", "scaling", "log10", "silog", "mae_mm", "irmse_per_km"):
        assert k in out
    assert out["scaling"] == "median" and out["n_frames"] == 3
    assert out["scale"]["mean"] == pytest.approx((2 / 3 + 2 / 4 + 2 / 5) / 3, abs=1e-12)
    json.dumps(out, allow_nan=False)  # no NaN anywhere


def test_combine_results_concatenates_sequences():
    a = evaluate(_batches(), EvalProtocol(), sequence="a")
    b = evaluate(_batches(), EvalProtocol(), sequence="b")
    c = combine_results([a, b])
    assert c.n_frames == 6
    assert list(c.frames["sequence"][:4]) == ["a"] * 4
    assert c.bin_sums["n"].sum() == 2 * 27
    assert c.summary["metrics"]["abs_rel"]["mean"] == pytest.approx(1.0, abs=1e-12)


def test_kept_samples_are_the_scored_prediction():
    gen = _batches()
    res = evaluate(gen, EvalProtocol(scaling="median"), keep_frames=[2], bin_edges_m=None)
    assert list(res.samples) == [("", 2)]
    np.testing.assert_allclose(res.samples[("", 2)], 2.0)  # median scaled onto the GT

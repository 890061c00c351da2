"""The streamed evaluation equals scoring the whole sequence's predictions at once, exactly."""

from __future__ import annotations

import numpy as np
import torch

from depthbench.datasets.format import Sequence
from depthbench.methods.evaluation import CLOUD_FRAMES, SAMPLES_PER_RUN, evaluate_and_record, predict_sequence
from depthbench.metrics import evaluate, protocol_for
from tests.conftest import write_small_sequence


class _Recorder:
    """Keeps what a RunWriter would write."""

    def __init__(self):
        self.evaluations, self.samples, self.clouds = [], [], []

    def write_evaluation(self, result):
        self.evaluations.append(result)

    def write_samples(self, frame, **kw):
        self.samples.append((frame, kw))

    def write_point_cloud_source(self, depth_m, T_world_cam, K, **kw):
        self.clouds.append((depth_m, T_world_cam, K, kw))


def _predict(images, K, extras):
    """A deterministic depth predictor: (B, 3, h, w) → (B, h, w) metres in [1.5, 3.5]."""
    return 1.5 + 2.0 * images.mean(dim=1)


def _whole_sequence(path, scaling, keep):
    """The reference: every prediction and GT of the sequence in memory, scored in 16-frame batches."""
    seq = Sequence(path)
    frames = np.arange(seq.num_frames)
    pred = predict_sequence(_predict, path, size=None, frames=frames)
    gt = seq.read_depth(frames)

    def batches():
        for s in range(0, len(frames), 16):
            yield frames[s:s + 16], torch.from_numpy(pred[s:s + 16]), torch.from_numpy(gt[s:s + 16])

    return evaluate(batches, protocol_for("synthetic", scaling=scaling), sequence=seq.sequence,
                    keep_frames=keep), pred


def test_streamed_evaluation_equals_the_whole_sequence(tmp_path):
    path = write_small_sequence(tmp_path / "synthetic" / "long.h5", n=37, with_sparse=False, with_imu=False)
    scalings = ("none", "median", "median-seq")
    for primary in ("none", "median-seq"):
        rec = _Recorder()
        got = evaluate_and_record(_predict, [path], dataset="synthetic", writer=rec, size=None, scalings=scalings,
                                  primary=primary)
        keep = set(np.linspace(0, 36, SAMPLES_PER_RUN).astype(int).tolist())
        for scaling in scalings:
            want, pred = _whole_sequence(path, scaling, keep if scaling == primary else set())
            r = got[scaling]
            assert set(r.frames) == set(want.frames)
            for key in want.frames:
                np.testing.assert_array_equal(r.frames[key], want.frames[key])
            for key in want.bin_sums:
                np.testing.assert_array_equal(r.bin_sums[key], want.bin_sums[key])
            assert r.sequence_ratios == want.sequence_ratios
            assert r.n_clipped == want.n_clipped
            assert sorted(r.samples) == sorted(want.samples)
            for key in want.samples:
                np.testing.assert_array_equal(r.samples[key], want.samples[key])
            if scaling == primary:
                depth, _, _, kw = rec.clouds[0]
                pick = np.linspace(0, 36, CLOUD_FRAMES).astype(int)
                scale = want.frames["scale"][pick] if scaling != "none" else np.ones(len(pick))
                np.testing.assert_array_equal(depth, pred[pick] * scale[:, None, None].astype(np.float32))
                np.testing.assert_array_equal(kw["frames"], pick)
        assert len(rec.samples) == SAMPLES_PER_RUN and len(rec.clouds) == 1
        assert [e.scaling for e in rec.evaluations] == list(scalings)
        assert np.isfinite(got["median"].frames["abs_rel"]).all() and got["none"].frames["abs_rel"].mean() > 0

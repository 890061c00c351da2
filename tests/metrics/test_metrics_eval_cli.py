"""``depthbench eval`` end to end: folders of .npy / 16-bit .png, HDF5 predictions, errors."""

from __future__ import annotations

import json

import cv2
import h5py
import numpy as np
import pytest
import torch

from depthbench.cli.main import main
from depthbench.metrics import EIGEN_METRICS, EvalProtocol, depth_metrics


@pytest.fixture
def seq_and_preds(tmp_path, depth_sequence):
    rng = np.random.default_rng(2)
    n, h, w = 5, 24, 32
    gt = rng.uniform(0.5, 6.0, (n, h, w)).astype(np.float32)
    gt[:, :3] = 0.0
    gt[3] = 0.0  # frame 3 has no GT: needs no prediction
    path = depth_sequence(tmp_path / "synthetic" / "seq.h5", gt, splits={"test": [1, 2]})
    pred = (gt * rng.uniform(0.7, 1.4, (n, h, w)) + 0.3).astype(np.float32)
    return path, gt, pred


def _run(capsys, argv):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def _expected(pred, gt, frames, **protocol):
    out = depth_metrics(torch.from_numpy(pred[frames]), torch.from_numpy(gt[frames]), EvalProtocol(**protocol))
    return {k: float(out[k].mean()) for k in EIGEN_METRICS}


def test_npy_folder_json(tmp_path, capsys, seq_and_preds):
    path, gt, pred = seq_and_preds
    folder = tmp_path / "preds"
    folder.mkdir()
    for i in (0, 1, 2, 4):
        np.save(folder / f"{i:06d}.npy", pred[i])
    code, out, err = _run(capsys, ["eval", "--data", str(path), "--pred", str(folder), "--json"])
    assert code == 0, err
    res = json.loads(out)
    assert res["n_frames"] == 4 and res["scaling"] == "none" and res["frames_without_gt"] == 1
    exp = _expected(pred, gt, [0, 1, 2, 4])
    for k in EIGEN_METRICS:
        assert res[k] == pytest.approx(exp[k], abs=1e-9)


def test_png_mm_lower_resolution_median_split(tmp_path, capsys, seq_and_preds):
    path, gt, pred = seq_and_preds
    folder = tmp_path / "png"
    folder.mkdir()
    small = {}
    for i in (1, 2):
        mm = np.round(cv2.resize(pred[i], (16, 12), interpolation=cv2.INTER_AREA) * 1000).astype(np.uint16)
        cv2.imwrite(str(folder / f"{i:06d}.png"), mm)
        small[i] = mm.astype(np.float32) / 1000
    code, out, err = _run(capsys, ["eval", "--data", str(path), "--pred", str(folder), "--scaling", "median",
                                   "--split", "test", "--json"])
    assert code == 0, err
    res = json.loads(out)
    ref = depth_metrics(torch.from_numpy(np.stack([small[1], small[2]])), torch.from_numpy(gt[[1, 2]]),
                        EvalProtocol(scaling="median"))
    assert res["n_frames"] == 2 and res["scaling"] == "median"
    assert res["abs_rel"] == pytest.approx(float(ref["abs_rel"].mean()), abs=1e-9)
    assert res["scale"]["mean"] == pytest.approx(float(ref["scale"].mean()), abs=1e-9)


def test_hdf5_predictions_and_table_output(tmp_path, capsys, seq_and_preds):
    path, gt, pred = seq_and_preds
    h5 = tmp_path / "pred.h5"
    with h5py.File(h5, "w") as f:
        f["pred/depth"] = pred
    per_frame = tmp_path / "frames.csv"
    code, out, err = _run(capsys, ["eval", "--data", str(path), "--pred", str(h5), "--per-frame", str(per_frame)])
    assert code == 0, err
    exp = _expected(pred, gt, [0, 1, 2, 4])
    assert f"{exp['abs_rel']:10.4f}" in out
    lines = per_frame.read_text().splitlines()
    assert lines[0].startswith("sequence,frame,scaling,n_valid,abs_rel") and len(lines) == 5


def test_missing_prediction_is_one_line_error(tmp_path, capsys, seq_and_preds):
    path, gt, pred = seq_and_preds
    folder = tmp_path / "preds"
    folder.mkdir()
    np.save(folder / "000000.npy", pred[0])
    code, out, err = _run(capsys, ["eval", "--data", str(path), "--pred", str(folder)])
    assert code == 2
    assert "no prediction for 3 frame(s)" in err and "000001.npy" in err and len(err.strip().splitlines()) == 1


def test_bad_prediction_files_named(tmp_path, capsys, seq_and_preds):
    path, gt, pred = seq_and_preds
    folder = tmp_path / "png8"
    folder.mkdir()
    for i in (0, 1, 2, 4):
        cv2.imwrite(str(folder / f"{i:06d}.png"), np.zeros((4, 4), np.uint8))
    code, _, err = _run(capsys, ["eval", "--data", str(path), "--pred", str(folder)])
    assert code == 2 and "000000.png" in err and "16-bit" in err
    h5 = tmp_path / "short.h5"
    with h5py.File(h5, "w") as f:
        f["pred/depth"] = pred[:2]
    code, _, err = _run(capsys, ["eval", "--data", str(path), "--pred", str(h5)])
    assert code == 2 and "2 maps but the sequence has 5 frames" in err
    code, _, err = _run(capsys, ["eval", "--data", str(path), "--pred", str(tmp_path / "nope")])
    assert code == 2 and "no such file" in err

"""``depthbench predict --images``: folders of mixed-size images, globs, videos; metric and relative."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from depthbench.cli.predict_images import colourise, working_size
from depthbench.datasets.ply import read_ply_points

SIZES = [(48, 64), (100, 75), (37, 120)]  # (H, W), mixed aspect ratios



@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """Three readable images of different sizes (PNG and JPEG), an unreadable file and a truncated JPEG."""
    folder = tmp_path_factory.mktemp("photos")
    rng = np.random.default_rng(0)
    for k, (h, w) in enumerate(SIZES):
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        cv2.imwrite(str(folder / (f"img{k}.png" if k != 1 else f"img{k}.jpg")), img)
    (folder / "notes.png").write_bytes(b"not an image at all")
    data = (folder / "img1.jpg").read_bytes()
    (folder / "cut.jpg").write_bytes(data[: len(data) // 2])
    return folder


@pytest.fixture(scope="module")
def trained_run(synthetic_root, tiny_checkpoint, tmp_path_factory):
    from depthbench.methods.base import build_config
    from depthbench.methods.selftune import SelfTune

    cfg = build_config(SelfTune, preset="tiny", overrides=[  # as small as a run gets: one step, 1 test frame
        "data.dataset=synthetic", f"data.root={synthetic_root}", f"student.checkpoint={tiny_checkpoint}",
        f"teacher.checkpoint={tiny_checkpoint}", "loop.epochs=1", "data.max_train_frames=2", "norm.stat_frames=1",
        "norm.warmup_steps=0", "data.eval_stride=100"])
    run_dir = tmp_path_factory.mktemp("run") / "selftune"
    SelfTune().run(cfg, run_dir, progress=False)
    return run_dir


def test_an_empty_image_file_is_skipped_in_one_line(tmp_path, tiny_checkpoint, run_cli):
    folder = tmp_path / "shots"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), np.full((48, 64, 3), 90, np.uint8))
    (folder / "b.png").write_bytes(b"")  # OpenCV's imdecode raises on an empty buffer
    rc, stdout, err = run_cli("predict", "--network", "tiny", "--checkpoint", str(tiny_checkpoint), "--images",
                              str(folder), "--out", str(tmp_path / "rel"), "--no-progress")
    assert rc == 0, err
    assert err.splitlines() == [f"depthbench predict: skipped {folder / 'b.png'}: empty file, expected an encoded "
                                "image"]


def test_working_size():
    assert working_size(480, 640, 384) == (288, 384)
    assert working_size(1280, 720, 384) == (384, 224)
    assert working_size(10, 1000, 384) == (64, 384)  # never below two multiples


def test_relative_network_on_mixed_images(photos, tmp_path, tiny_checkpoint, run_cli):
    out = tmp_path / "rel"
    rc, stdout, err = run_cli("predict", "--network", "tiny", "--checkpoint", str(tiny_checkpoint), "--images",
                           str(photos), "--out", str(out), "--colorbar", "--side-by-side", "--no-progress")
    assert rc == 0, err
    assert stdout.strip() == f"3 relative inverse depth maps (unknown scale and shift) -> {out}; 2 input(s) skipped"
    assert err.splitlines() == [f"depthbench predict: skipped {photos / 'cut.jpg'}: truncated JPEG (no end-of-image "
                                "marker)",
                                f"depthbench predict: skipped {photos / 'notes.png'}: cannot decode the image "
                                "(truncated, damaged or not an image)"]
    for k, (h, w) in enumerate(SIZES):
        rel = np.load(out / f"img{k}.relative_inverse_depth.npy")
        assert rel.shape == (h, w) and rel.dtype == np.float32 and np.isfinite(rel).all()
        colour = cv2.imread(str(out / f"img{k}.relative.color.png"))
        assert colour.shape[0] == h and colour.shape[1] > w  # with the colour bar
        side = cv2.imread(str(out / f"img{k}.relative.side.png"))
        assert side.shape[1] == w + colour.shape[1]
    assert not list(out.glob("*.depth_mm.png")) and not list(out.glob("*.depth_m.npy"))
    manifest = json.loads((out / "predictions.json").read_text())
    assert manifest["mode"] == "relative" and "unknown scale and shift" in manifest["model"]["units"]
    assert len(manifest["written"]) == 3 and [s["input"] for s in manifest["skipped"]] == \
        [str(photos / "cut.jpg"), str(photos / "notes.png")]


def test_relative_network_refuses_a_point_cloud(photos, tmp_path, tiny_checkpoint, run_cli):
    rc, _, err = run_cli("predict", "--network", "tiny", "--checkpoint", str(tiny_checkpoint), "--images",
                      str(photos), "--out", str(tmp_path / "o"), "--intrinsics", "50,50,32,24")
    assert rc == 2 and "a point cloud, which needs metric depth: use --run RUN" in err


def test_shipped_network_on_a_glob(photos, tmp_path, run_cli):
    rc, stdout, err = run_cli("predict", "--network", "teacher_large", "--checkpoint", "release:teacher", "--images",
                           str(photos / "img*"), "--out", str(tmp_path / "o"), "--no-progress")
    assert rc == 0, err
    assert stdout.startswith("3 relative inverse depth maps")


def test_metric_run_with_png_mm_and_point_cloud(photos, tmp_path, trained_run, run_cli):
    out = tmp_path / "metric"
    rc, stdout, err = run_cli("predict", "--run", str(trained_run), "--images", str(photos), "--out", str(out),
                           "--intrinsics", "60,60,31.5,23.5", "--no-progress")
    assert rc == 0, err
    assert stdout.startswith(f"3 metric depth maps -> {out}")
    for k, (h, w) in enumerate(SIZES):
        depth = np.load(out / f"img{k}.depth_m.npy")
        assert depth.shape == (h, w) and (depth > 0).all()
        mm = cv2.imread(str(out / f"img{k}.depth_mm.png"), cv2.IMREAD_UNCHANGED)
        assert mm.dtype == np.uint16
        np.testing.assert_array_equal(mm, np.clip(np.round(depth * 1000), 0, 65535).astype(np.uint16))
    # the cloud of img0 (48 x 64, every pixel): z is the depth, x = (u - cx) z / fx
    xyz, rgb = read_ply_points(out / "img0.ply")
    depth = np.load(out / "img0.depth_m.npy")
    keep = depth.reshape(-1) <= 6.0
    assert len(xyz) == int(keep.sum()) and rgb is not None
    v, u = np.divmod(np.arange(48 * 64), 64)
    np.testing.assert_allclose(xyz[:, 2], depth.reshape(-1)[keep], rtol=1e-6)
    np.testing.assert_allclose(xyz[:, 0], ((u - 31.5) / 60 * depth.reshape(-1))[keep], rtol=1e-5, atol=1e-6)
    assert json.loads((out / "predictions.json").read_text())["mode"] == "metric"


def test_video_input_and_stride(tmp_path, tiny_checkpoint, run_cli):
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for k in range(5):
        writer.write(np.full((48, 64, 3), 40 * k, np.uint8))
    writer.release()
    rc, stdout, err = run_cli("predict", "--network", "tiny", "--checkpoint", str(tiny_checkpoint), "--images",
                           str(video), "--stride", "2", "--out", str(tmp_path / "v"), "--no-progress")
    assert rc == 0, err
    assert sorted(p.name for p in (tmp_path / "v").glob("*.npy")) == [
        f"frame_{k:06d}.relative_inverse_depth.npy" for k in (0, 2, 4)]


def test_argument_errors(photos, tmp_path, tiny_checkpoint, run_cli):
    rc, _, err = run_cli("predict", "--images", str(photos), "--out", str(tmp_path / "o"))
    assert rc == 2 and "--images needs a model: --run RUN (metric) or --network NAME --checkpoint FILE" in err
    rc, _, err = run_cli("predict", "--network", "tiny", "--images", str(photos), "--out", str(tmp_path / "o"))
    assert rc == 2 and "--network needs --checkpoint FILE" in err
    rc, _, err = run_cli("predict", "--network", "tiny", "--checkpoint", str(tiny_checkpoint), "--images",
                      str(tmp_path / "nothing*.png"), "--out", str(tmp_path / "o"))
    assert rc == 2 and "the pattern matches no file" in err
    rc, _, err = run_cli("predict", "--run", "x", "--out", str(tmp_path / "o"))
    assert rc == 2 and "give --run RUN with --data FILE.h5 (a sequence) or with --images" in err


def test_colourise_is_bright_near_and_labels_metres():
    inv = np.tile(np.linspace(0.1, 1.0, 50), (40, 1))  # 10 m on the left, 1 m on the right
    out = colourise(inv, colorbar=False, metric=True)
    assert out.shape == (40, 50, 3) and out[:, -1].sum() > out[:, 0].sum()
    with_bar = colourise(inv, colorbar=True, metric=True)
    assert with_bar.shape[0] == 40 and with_bar.shape[1] > 50


def test_the_bounds_warning_follows_the_runs_recorded_range(trained_run, photos, synthetic_root, tmp_path, run_cli):
    # a run whose summary records its depth range gets the check (as at training time); a run
    # without one (a median-scaled method) never does, whatever its config's bounds
    import shutil

    pinned = tmp_path / "pinned"
    shutil.copytree(trained_run, pinned)
    summary = json.loads((pinned / "summary.json").read_text())
    summary["prediction_range"].update(min_depth_m=0.001, max_depth_m=0.002)  # every depth is "at the far bound"
    (pinned / "summary.json").write_text(json.dumps(summary))
    data = synthetic_root / "synthetic" / "V2_01_easy.h5"
    for k, args in enumerate((["--images", str(photos)], ["--data", str(data)])):
        rc, out, err = run_cli("predict", "--run", str(pinned), *args, "--out", str(tmp_path / f"p{k}"),
                               "--no-progress")
        assert rc == 0, err
        warning = [line for line in (out + err).splitlines() if line.startswith("WARNING")]
        assert len(warning) == 1 and "100.0 % of predicted pixels are at the depth bounds" in warning[0]
    del summary["prediction_range"]
    (pinned / "summary.json").write_text(json.dumps(summary))
    rc, out, err = run_cli("predict", "--run", str(pinned), "--images", str(photos), "--out", str(tmp_path / "q"),
                           "--no-progress")
    assert rc == 0, err
    assert "WARNING" not in out + err

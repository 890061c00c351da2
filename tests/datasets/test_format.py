"""The HDF5 sequence format: writer, reader, snippets, atomic output."""

from __future__ import annotations

import pickle
import sys
import zlib

import h5py
import numpy as np
import pytest
import torch

from depthbench.core.errors import FormatError, ShapeError
from depthbench.datasets.format import (
    FORMAT_NAME,
    ChunkEncoder,
    Sequence,
    SequenceWriter,
    chunk_encoder,
    compression_options,
    sequence_path,
)
from depthbench.datasets.loader import SnippetDataset, splat_sparse
from depthbench.datasets.validate import validate_file

K = np.array([[50.0, 0.0, 31.5], [0.0, 50.0, 23.5], [0.0, 0.0, 1.0]])


def test_round_trip(small_sequence):
    seq = Sequence(small_sequence)
    assert (seq.dataset, seq.sequence, seq.num_frames) == ("synthetic", "seq", 6)
    assert (seq.height, seq.width, seq.channels) == (48, 64, 3)
    np.testing.assert_array_equal(seq.K, K)
    np.testing.assert_array_equal(seq.t_ns, 1_000_000_000 + np.arange(6) * 50_000_000)
    assert seq.pose_sources == ["gt", "vio-sim"] and seq.sparse_sources == ["vio-sim"]
    assert seq.has_depth and seq.imu_samples == 24 and seq.splits == ["test"]
    np.testing.assert_allclose(seq.poses("gt")[:, 0, 3], 0.1 * np.arange(6))
    np.testing.assert_allclose(seq.poses("vio-sim")[:, 0, 3], 0.101 * np.arange(6))
    assert seq.pose_info("gt") == {"metric": True, "description": "ground truth"}
    assert seq.depth_m(4)[0, 0] == pytest.approx(2.4)
    uv, d = seq.sparse("vio-sim", 2)
    np.testing.assert_array_equal(uv, [[1, 2], [10, 20], [30, 5]])
    np.testing.assert_array_equal(d, [4.0, 4.0, 4.0])
    assert seq.sparse("vio-sim", 3)[0].shape == (1, 2)
    np.testing.assert_array_equal(seq.split("test"), [1, 3])
    imu = seq.imu()
    assert len(imu) == 24 and imu.accel[0, 2] == pytest.approx(9.81)
    assert seq.raw_params == {"fx": 50.0}
    assert seq.read_images([0, 5]).shape == (2, 48, 64, 3)


def test_image_bytes_survive_compression(tmp_path):
    rng = np.random.default_rng(1)
    images = rng.integers(0, 256, (3, 20, 30, 1), dtype=np.uint8)
    depth = rng.uniform(0.1, 10, (3, 20, 30)).astype(np.float32)
    path = tmp_path / "a.h5"
    for compression in ("gzip", "lzf", "none"):
        with SequenceWriter(path, dataset="d", sequence="s", K=K, width=30, height=20, channels=1,
                            compression=compression) as w:
            for i in range(3):
                w.add_frame(i + 1, images[i, ..., 0], depth_m=depth[i])
        seq = Sequence(path)
        np.testing.assert_array_equal(seq.read_images([0, 1, 2]), images)
        np.testing.assert_array_equal(seq.read_depth([0, 1, 2]), depth)
        seq.close()


def _inflated(chunk: bytes, compression: str) -> bytes:
    return zlib.decompress(chunk) if compression == "gzip" else chunk


@pytest.mark.parametrize("compression", ["gzip", "none"])
def test_encoded_chunks_inflate_to_the_bytes_hdf5s_filters_deflate(tmp_path, compression):
    """The writer stores each frame as a chunk it encoded itself (or a worker did): a zlib stream
    (ISA-L's) that inflates to the very bytes HDF5's filter pipeline (shuffle for float32, then
    deflate) compresses for that frame, and that h5py reads back as the frame."""
    rng = np.random.default_rng(2)
    # smooth enough to compress, with noise so that the bytes are not trivial
    image = (np.add.outer(np.arange(20), np.arange(30)) * 4 % 256 + rng.integers(0, 3, (20, 30))).astype(np.uint8)
    depth = rng.uniform(0.1, 10, (20, 30)).astype(np.float32)
    encoder = chunk_encoder(compression)
    with h5py.File(tmp_path / "filters.h5", "w") as f:
        for name, a in (("image", image[..., None]), ("depth", depth)):
            f.create_dataset(name, data=a[None], chunks=(1, *a.shape), **compression_options(compression, a.dtype))
            filter_mask, stored = f[name].id.read_direct_chunk((0,) * (a.ndim + 1))
            assert filter_mask == 0
            assert _inflated(encoder.encode(a), compression) == _inflated(stored, compression), name
    path = tmp_path / "s.h5"
    with SequenceWriter(path, dataset="d", sequence="s", K=K, width=30, height=20, channels=1,
                        compression=compression) as w:
        w.add_frame(1, image, depth_m=depth)
        w.add_frame(2, image, depth_m=depth, image_chunk=w.encoder.encode(255 - image[..., None]),
                    depth_chunk=w.encoder.encode(2 * depth))
    seq = Sequence(path)
    # a given chunk is what is stored (the worker's encoding of the frame it returned)
    np.testing.assert_array_equal(seq.read_images([0, 1])[..., 0], np.stack([image, 255 - image]))
    np.testing.assert_array_equal(seq.read_depth([0, 1]), np.stack([depth, 2 * depth]))
    seq.close()
    with h5py.File(path) as f:
        mask, stored = f["frames/image"].id.read_direct_chunk((0, 0, 0, 0))
        assert mask == 0 and stored == encoder.encode(image[..., None])
        assert (len(stored) < image.nbytes) == (compression == "gzip")


def test_chunks_are_deflated_by_isal_and_by_zlib_without_it(tmp_path, monkeypatch):
    """With ``isal`` installed the chunks are ISA-L's deflate at ISAL_LEVEL (its own bytes, not
    zlib's); without it zlib's at GZIP_LEVEL. Either way h5py reads the same frame."""
    from isal import isal_zlib

    from depthbench.datasets import format as fmt

    rng = np.random.default_rng(5)
    image = (np.add.outer(np.arange(64), np.arange(96)) % 256 + rng.integers(0, 9, (64, 96))).astype(np.uint8)
    depth = rng.uniform(0.1, 10, (64, 96)).astype(np.float32)
    shuffled = np.ascontiguousarray(depth.view(np.uint8).reshape(-1, 4).T).tobytes()
    encoder = chunk_encoder("gzip")
    assert encoder.encode(image) == isal_zlib.compress(image.tobytes(), level=fmt.ISAL_LEVEL)
    assert encoder.encode(depth) == isal_zlib.compress(shuffled, level=fmt.ISAL_LEVEL)
    assert encoder.encode(image) != zlib.compress(image.tobytes(), fmt.GZIP_LEVEL)  # not zlib's stream
    monkeypatch.setitem(sys.modules, "isal", None)  # as if isal were not installed
    fmt._deflate.cache_clear()
    try:
        assert encoder.encode(image) == zlib.compress(image.tobytes(), fmt.GZIP_LEVEL)
        assert encoder.encode(depth) == zlib.compress(shuffled, fmt.GZIP_LEVEL)
        with SequenceWriter(tmp_path / "z.h5", dataset="d", sequence="s", K=K, width=96, height=64,
                            channels=1) as w:
            w.add_frame(1, image, depth_m=depth)
    finally:
        fmt._deflate.cache_clear()
    seq = Sequence(tmp_path / "z.h5")
    np.testing.assert_array_equal(seq.read_images([0])[0, ..., 0], image)
    np.testing.assert_array_equal(seq.read_depth([0])[0], depth)
    seq.close()


def test_lzf_has_no_encoder_and_is_written_through_the_filters():
    assert chunk_encoder("lzf") is None
    with pytest.raises(ShapeError, match="no chunk encoder for compression 'lzf'"):
        ChunkEncoder("lzf")


def test_snippet(small_sequence):
    seq = Sequence(small_sequence)
    np.testing.assert_array_equal(seq.snippet_centres((-1, 0, 1)), [1, 2, 3, 4])
    np.testing.assert_array_equal(seq.snippet_centres((-2, 0), candidates=[0, 1, 2, 5]), [2, 5])
    s = seq.snippet(2, pose_source="gt", sparse_source="vio-sim", with_depth=True)
    assert s.ref == 1 and s.images.shape == (3, 48, 64, 3)
    np.testing.assert_allclose(s.T_world_cam[:, 0, 3], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(s.t_ns, seq.t_ns[[1, 2, 3]])
    np.testing.assert_array_equal(s.images[1], seq.image(2))
    assert s.depth_m[0, 0] == pytest.approx(2.2) and s.sparse_depth_m.tolist() == [4.0, 4.0, 4.0]
    with pytest.raises(FormatError, match="out of range"):
        seq.snippet(0)
    with pytest.raises(ShapeError, match="must contain 0"):
        seq.snippet(2, (-1, 1))


def test_reader_pickles_without_handle_and_reopens(small_sequence):
    seq = Sequence(small_sequence)
    seq.image(0)
    clone = pickle.loads(pickle.dumps(seq))
    assert clone._h5 is None
    np.testing.assert_array_equal(clone.image(3), seq.image(3))


def test_snippet_dataset(small_sequence):
    ds = SnippetDataset([small_sequence, small_sequence], split="test", pose_source="vio-sim",
                        sparse_source="vio-sim", with_depth=True)
    assert len(ds) == 4  # targets 1 and 3 of each file
    item = ds[1]
    assert item["images"].shape == (3, 3, 48, 64) and item["images"].dtype.is_floating_point
    assert int(item["index"]) == 3 and int(item["sequence_id"]) == 0
    np.testing.assert_allclose(item["T_world_cam"][:, 0, 3].numpy(), [0.202, 0.303, 0.404], rtol=1e-6)
    assert float(item["images"].max()) <= 1.0
    assert item["depth_m"].shape == (1, 48, 64) and float(item["depth_m"][0, 0, 0]) == pytest.approx(2.3)
    sparse = item["sparse_depth_m"][0].numpy()
    assert sparse[2, 1] == pytest.approx(5.0) and np.count_nonzero(sparse) == 1


def test_splat_sparse_keeps_nearest():
    uv = np.array([[1.2, 0.8], [0.9, 1.1], [5.0, 5.0], [-3.0, 0.0]], np.float32)
    out = splat_sparse(uv, np.array([3.0, 2.0, 4.0, 1.0], np.float32), 4, 4)
    assert out[1, 1] == 2.0 and np.count_nonzero(out) == 1


def test_crash_leaves_no_file(tmp_path):
    path = tmp_path / "x" / "s.h5"
    with pytest.raises(RuntimeError):
        with SequenceWriter(path, dataset="d", sequence="s", K=K, width=8, height=4, channels=1) as w:
            w.add_frame(1, np.zeros((4, 8), np.uint8))
            assert (tmp_path / "x" / "s.h5.partial").exists()
            raise RuntimeError("crash in the middle")
    assert not path.exists() and not (tmp_path / "x" / "s.h5.partial").exists()


def test_empty_sequence_is_rejected(tmp_path):
    path = tmp_path / "s.h5"
    with pytest.raises(FormatError, match="empty sequence"):
        with SequenceWriter(path, dataset="d", sequence="s", K=K, width=8, height=4, channels=1):
            pass
    assert not path.exists()


def test_writer_rejects_bad_frames(tmp_path):
    w = SequenceWriter(tmp_path / "s.h5", dataset="d", sequence="s", K=K, width=8, height=4, channels=1)
    w.add_frame(10, np.zeros((4, 8), np.uint8), poses={"gt": np.eye(4)})
    with pytest.raises(ShapeError, match="not greater than the previous"):
        w.add_frame(10, np.zeros((4, 8), np.uint8), poses={"gt": np.eye(4)})
    with pytest.raises(ShapeError, match=r"image: expected shape \(4, 8, 1\)"):
        w.add_frame(11, np.zeros((4, 9), np.uint8), poses={"gt": np.eye(4)})
    with pytest.raises(ShapeError, match="expected uint8"):
        w.add_frame(11, np.zeros((4, 8), np.float32), poses={"gt": np.eye(4)})
    with pytest.raises(ShapeError, match="pose sources"):
        w.add_frame(11, np.zeros((4, 8), np.uint8))
    with pytest.raises(ShapeError, match="depth given for some frames"):
        w.add_frame(11, np.zeros((4, 8), np.uint8), depth_m=np.ones((4, 8)), poses={"gt": np.eye(4)})
    w.set_poses("vio", np.stack([np.eye(4)] * 2), metric=True)
    with pytest.raises(ShapeError, match="2 poses for 1 frames"):
        w.close()
    assert not (tmp_path / "s.h5").exists() and not (tmp_path / "s.h5.partial").exists()


def test_a_refused_frame_leaves_nothing_and_the_writer_goes_on(tmp_path):
    """Every check of a frame runs before anything of it is stored, and the timestamps and poses
    kept for close() are the accepted frames' only."""
    path = tmp_path / "s.h5"
    images = [np.full((4, 8), v, np.uint8) for v in (10, 20, 30)]
    T = np.eye(4)
    T_bad = np.eye(4)
    T_bad[0, 3] = np.nan
    with SequenceWriter(path, dataset="d", sequence="s", K=K, width=8, height=4, channels=1) as w:
        w.set_poses("gt", np.stack([np.eye(4)] * 2), metric=True)
        with pytest.raises(ShapeError, match="already stored by set_poses"):
            w.add_frame(1, images[0], poses={"gt": T})
        w.add_frame(1, images[0], poses={"vio": T})
        with pytest.raises(ShapeError, match="pose is not finite"):
            w.add_frame(2, images[1], poses={"vio": T_bad})
        T2 = np.eye(4)
        T2[2, 3] = 0.5
        assert w.add_frame(3, images[2], poses={"vio": T2}) == 1
    seq = Sequence(path)
    np.testing.assert_array_equal(seq.t_ns, [1, 3])
    np.testing.assert_array_equal(seq.read_images([0, 1])[..., 0], np.stack([images[0], images[2]]))
    np.testing.assert_array_equal(seq.poses("vio"), np.stack([T, T2]))
    seq.close()


def test_reader_rejects_foreign_files(tmp_path):
    import h5py

    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(FormatError, match="not a depthbench sequence"):
        Sequence(path)
    with pytest.raises(FormatError, match="no such file"):
        Sequence(tmp_path / "missing.h5")
    (tmp_path / "text.h5").write_text("hello")
    with pytest.raises(FormatError, match="cannot open as HDF5"):
        Sequence(tmp_path / "text.h5")


def test_written_file_validates_and_has_documented_attrs(small_sequence):
    import h5py

    assert validate_file(small_sequence) == []
    with h5py.File(small_sequence) as f:
        assert f.attrs["format"] == FORMAT_NAME and f.attrs["format_version"] == 1
        assert f.attrs["created_with"].startswith("depthbench ")
        assert f["frames/image"].chunks == (1, 48, 64, 3)
        assert f["frames/image"].compression == "gzip" and f["frames/depth"].shuffle
        np.testing.assert_array_equal(f["sparse/vio-sim/offsets"][()], [0, 1, 3, 6, 7, 9, 12])


def test_sequence_path():
    assert str(sequence_path("root", "euroc", "V1_01_easy")) == "root/euroc/V1_01_easy.h5"


def test_snippet_dataset_resizes_images_k_depth_and_sparse(small_sequence):
    ds = SnippetDataset([small_sequence], pose_source="gt", sparse_source="vio-sim", with_depth=True, size=(24, 32))
    item = ds[1]  # target frame 2: sparse points (1, 2), (10, 20), (30, 5) at 48 x 64
    assert item["images"].shape == (3, 3, 24, 32) and item["depth_m"].shape == (1, 24, 32)
    K = item["K"].numpy()
    np.testing.assert_allclose([K[0, 0], K[1, 1], K[0, 2], K[1, 2]], [25.0, 25.0, 15.5, 11.5])
    sparse = item["sparse_depth_m"][0].numpy()
    # (10, 20) -> ((10.5) / 2 - 0.5, (20.5) / 2 - 0.5) = (4.75, 9.75) -> pixel (5, 10)
    assert sparse[10, 5] == pytest.approx(4.0) and np.count_nonzero(sparse) == 3
    assert float(item["depth_m"][0, 0, 0]) == pytest.approx(2.2)


# -- sparse attributes, the raw camera, adding sources to a finished file ---------------------------


def test_sparse_info_attrs_and_legacy_default(tmp_path):
    from depthbench.datasets.format import SparseSource

    path = tmp_path / "s.h5"
    with SequenceWriter(path, dataset="x", sequence="s", K=np.eye(3), width=4, height=3, channels=1) as w:
        for i in range(2):
            w.add_frame(i + 1, np.zeros((3, 4), np.uint8), sparse={"gt-sample-100": ([[1.0, 1.0]], [2.0])})
        w.set_sparse("vins", SparseSource.from_frames([([[0.0, 0.0]], [1.5]), ([], [])], description="from a bag"))
    seq = Sequence(path)
    assert seq.sparse_info("gt-sample-100") == {"gt_derived": True, "description": ""}
    assert seq.sparse_info("vins") == {"gt_derived": False, "description": "from a bag"}
    assert list(seq.sparse_offsets("vins")) == [0, 1, 1]
    seq.close()
    with h5py.File(path, "r+") as f:  # a file written before the attributes existed
        for name in ("gt-sample-100", "vins"):
            del f["sparse"][name].attrs["gt_derived"]
            del f["sparse"][name].attrs["description"]
    seq = Sequence(path)
    assert seq.sparse_info("gt-sample-100") == {"gt_derived": True, "description": ""}
    assert seq.sparse_info("vins") == {"gt_derived": False, "description": ""}


def test_raw_camera_round_trip(tmp_path, small_sequence):
    from depthbench.geometry.cameras import KannalaBrandtCamera, RadTanCamera

    for cam in (RadTanCamera(64, 48, 50.0, 51.0, 31.2, 23.9, k1=-0.2, k2=0.05, p1=0.001, p2=-0.002, k3=0.01),
                KannalaBrandtCamera(64, 48, 30.0, 30.5, 32.0, 24.0, k1=0.01, k2=-0.02, k3=0.003, k4=-0.001)):
        path = tmp_path / f"{cam.model}.h5"
        with SequenceWriter(path, dataset="x", sequence="s", K=np.eye(3), width=4, height=3, channels=1,
                            raw_camera=cam) as w:
            w.add_frame(1, np.zeros((3, 4), np.uint8))
        assert Sequence(path).raw_camera() == cam
    assert Sequence(small_sequence).raw_camera() is None  # written without one


def test_add_sources_is_atomic_and_checked(small_sequence):
    from depthbench.core.errors import FormatError
    from depthbench.datasets.format import SparseSource, add_sources

    seq = Sequence(small_sequence)
    n = seq.num_frames
    T = seq.poses("gt").copy()
    T[:, 1, 3] += 0.5
    src = SparseSource.from_frames([([[5.0, 6.0]], [3.0])] * n, description="test points")
    add_sources(small_sequence, poses={"shifted": (T, True, "gt shifted")}, sparse={"pts": src}, note="test import")
    seq = Sequence(small_sequence)
    np.testing.assert_array_equal(seq.poses("shifted"), T)
    assert seq.pose_info("shifted") == {"metric": True, "description": "gt shifted"}
    assert seq.sparse_info("pts") == {"gt_derived": False, "description": "test points"}
    assert seq.source.endswith("; test import") and validate_file(small_sequence) == []
    before = small_sequence.read_bytes()
    with pytest.raises(FormatError, match="already has a sparse source 'pts'"):
        add_sources(small_sequence, sparse={"pts": src})
    with pytest.raises(FormatError, match="'gt' is reserved for ground truth"):
        add_sources(small_sequence, poses={"gt": (T, True, "")})
    bad = SparseSource.from_frames([([[500.0, 6.0]], [3.0])] * n)  # outside the 64 x 48 image
    with pytest.raises(FormatError, match="would be invalid: /sparse/far/uv: row 0 lies outside the 64 x 48 image"):
        add_sources(small_sequence, sparse={"far": bad})
    with pytest.raises(ShapeError, match="offsets cover 2 frames, the file has 6"):
        add_sources(small_sequence, sparse={"short": SparseSource.from_frames([([], [])] * 2)})
    assert small_sequence.read_bytes() == before
    assert not small_sequence.with_name(small_sequence.name + ".partial").exists()


@pytest.mark.parametrize("size", [None, (24, 32)])
def test_frame_cache_gives_the_same_items_and_keeps_to_its_budget(small_sequence, size):
    plain = SnippetDataset([small_sequence], pose_source="gt", with_depth=True, size=size)
    cached = SnippetDataset([small_sequence], pose_source="gt", with_depth=True, size=size, cache_mb=1)
    frame_bytes = (24 * 32 if size else 48 * 64) * 3
    for _epoch in range(2):  # the second pass reads every frame from the cache
        for k in range(len(plain)):
            a, b = plain[k], cached[k]
            assert a.keys() == b.keys()
            for key in a:
                assert torch.equal(a[key], b[key]), key
    assert len(cached._frames) == 6 and cached._cached_bytes == 6 * frame_bytes  # each frame once
    # a budget of two and a half frames keeps two; the others are read every time, the same
    small = SnippetDataset([small_sequence], pose_source="gt", size=size, cache_mb=2.5 * frame_bytes / 2**20)
    for k in range(len(plain)):
        assert torch.equal(small[k]["images"], plain[k]["images"])
    assert len(small._frames) == 2 and small._cached_bytes == 2 * frame_bytes
    # a worker process gets the dataset without its cache
    copy = pickle.loads(pickle.dumps(cached))
    assert copy._frames == {} and copy._cached_bytes == 0 and torch.equal(copy[0]["images"], plain[0]["images"])

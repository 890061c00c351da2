"""A PyTorch ``Dataset`` of temporal snippets over one or more sequence files.

Each item is a dict of tensors (the keys and shapes are the contract every method relies on)::

    "images"          (S, 3, H, W) float32 in [0, 1], frames i + offsets (grey replicated to 3
                      channels, so every network sees RGB; ``rgb=False`` keeps the stored C)
    "K"               (3, 3) float32 pixels
    "T_world_cam"     (S, 4, 4) float32, poses of ``pose_source`` (absent if pose_source is None)
    "depth_m"         (1, H, W) float32 GT depth of the target, 0 = invalid (only if with_depth)
    "sparse_depth_m"  (1, H, W) float32 sparse depths splatted to their nearest pixel, 0 = none
                      (only if sparse_source is given)
    "index"           () int64 target frame index;  "sequence_id" () int64 position in ``paths``
    "grey"            () bool, the stored images are grey (replicated to RGB in "images")

S = len(offsets) and position ``ref`` (where offsets == 0) is the target frame. With ``size``,
images are resized (area averaging), K follows (pixel-centre convention), depth is resized by
nearest neighbour and sparse points are scaled before splatting. Files are opened lazily, once
per worker process (see :class:`~depthbench.datasets.format.Sequence`).

With ``cache_mb``, each process keeps the frames it has read and resized (uint8, as stored) up to
that many MiB: a training loop reads every frame once per epoch and once per snippet it is in
(three times with snippets t-1, t, t+1), and the reads and resizes were most of an item's cost.
Cached or not, an item is the same bytes.
"""

from __future__ import annotations

import os
from collections.abc import Sequence as TypingSequence

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset

from depthbench.datasets.format import Sequence
from depthbench.geometry.cameras import resize_intrinsics

__all__ = ["SnippetDataset", "splat_sparse"]


def splat_sparse(uv: np.ndarray, depth_m: np.ndarray, height: int, width: int) -> np.ndarray:
    """Sparse points to a (H, W) float32 map: each depth at its nearest pixel, 0 elsewhere.

    Args:
        uv: (M, 2) float32 pixel coordinates (u right, v down, pixel centres at integers).
        depth_m: (M,) float32 metres.
    Where two points share a pixel the nearer one is kept.
    """
    out = np.zeros((height, width), dtype=np.float32)
    if len(depth_m) == 0:
        return out
    # a validated file has only finite points inside the image; others never reach the integer cast
    usable = (np.abs(uv) < 2**31).all(axis=1) & np.isfinite(depth_m)
    uv, depth_m = uv[usable], depth_m[usable]
    u = np.rint(uv[:, 0]).astype(np.int64)
    v = np.rint(uv[:, 1]).astype(np.int64)
    keep = (u >= 0) & (u < width) & (v >= 0) & (v < height) & (depth_m > 0)
    u, v, d = u[keep], v[keep], depth_m[keep]
    order = np.argsort(-d)  # far first, so nearer points overwrite
    out[v[order], u[order]] = d[order]
    return out


class SnippetDataset(Dataset):
    """Snippets ``i + offsets`` from several sequence files.

    Args:
        paths: sequence files (or open :class:`Sequence` objects).
        offsets: frame offsets of a snippet, containing 0 (default t-1, t, t+1).
        split: per-file split name to draw target frames from (None: every frame).
        pose_source: name of the pose source to return (None: no poses).
        sparse_source: name of a sparse source to splat into ``sparse_depth_m`` (None: none).
        with_depth: include the target's GT depth (evaluation only; never for training losses).
        size: (height, width) to resize to, or None for the stored size.
        candidates: per-file target frames (a list of index arrays, one per path) instead of
            ``split``.
        rgb: replicate grey images to three channels.
        cache_mb: MiB of read (and resized) frames kept per process; 0 keeps none. Frames beyond
            the budget are read each time.
    """

    def __init__(
        self,
        paths: TypingSequence[str | os.PathLike | Sequence],
        *,
        offsets: TypingSequence[int] = (-1, 0, 1),
        split: str | None = None,
        pose_source: str | None = None,
        sparse_source: str | None = None,
        with_depth: bool = False,
        size: tuple[int, int] | None = None,
        candidates: TypingSequence[np.ndarray] | None = None,
        rgb: bool = True,
        cache_mb: float = 0,
    ):
        self.rgb = rgb
        self.cache_bytes = int(cache_mb * 2**20)
        self._frames: dict[tuple[int, int], np.ndarray] = {}
        self._cached_bytes = 0
        self.sequences = [p if isinstance(p, Sequence) else Sequence(p) for p in paths]
        self.size = None if size is None else (int(size[0]), int(size[1]))
        self.offsets = tuple(int(o) for o in offsets)
        self.pose_source = pose_source
        self.sparse_source = sparse_source
        self.with_depth = with_depth
        items = []
        for sid, seq in enumerate(self.sequences):
            cand = candidates[sid] if candidates is not None else (seq.split(split) if split is not None else None)
            centres = seq.snippet_centres(self.offsets, cand)
            items.append(np.stack([np.full(len(centres), sid), centres], axis=1))
        self.items = np.concatenate(items, axis=0) if items else np.zeros((0, 2), np.int64)

    def __len__(self) -> int:
        return int(self.items.shape[0])

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)  # a worker process starts with an empty cache
        state["_frames"], state["_cached_bytes"] = {}, 0
        return state

    def _resized(self, im: np.ndarray) -> np.ndarray:
        """(h, w, C) uint8 stored image -> (H, W, C) at ``size`` (area averaging when shrinking)."""
        nh, nw = self.size
        interp = cv2.INTER_AREA if nh < im.shape[0] else cv2.INTER_LINEAR
        return cv2.resize(im, (nw, nh), interpolation=interp).reshape(nh, nw, -1)

    def _images(self, sid: int, frames: np.ndarray) -> np.ndarray:
        """(S, H, W, C) uint8 frames of sequence ``sid`` at ``size``: kept ones from the frame cache,
        the others read (in one call) and resized, and kept while the budget allows."""
        seq = self.sequences[sid]
        missing = [int(j) for j in frames if (sid, int(j)) not in self._frames]
        read = dict(zip(missing, seq.read_images(missing), strict=True)) if missing else {}
        out = []
        for j in (int(j) for j in frames):
            im = self._frames.get((sid, j))
            if im is None:
                im = read[j]
                if self.size is not None and self.size != (seq.height, seq.width):
                    im = self._resized(im)
                if self._cached_bytes + im.nbytes <= self.cache_bytes:
                    self._frames[(sid, j)] = im
                    self._cached_bytes += im.nbytes
            out.append(im)
        return np.stack(out)

    def __getitem__(self, k: int) -> dict[str, torch.Tensor]:
        sid, i = (int(x) for x in self.items[k])
        seq = self.sequences[sid]
        snip = seq.snippet(i, self.offsets, pose_source=self.pose_source, sparse_source=self.sparse_source,
                           with_depth=self.with_depth, with_images=False)
        images_np = self._images(sid, i + np.asarray(self.offsets))  # at ``size`` already
        K, depth = snip.K, snip.depth_m
        h, w = seq.height, seq.width
        uv = snip.sparse_uv
        if self.size is not None and self.size != (h, w):
            nh, nw = self.size
            K = resize_intrinsics(K, (h, w), (nh, nw))
            if depth is not None:
                depth = cv2.resize(depth, (nw, nh), interpolation=cv2.INTER_NEAREST)
            if uv is not None:
                uv = (uv + 0.5) * np.array([nw / w, nh / h], np.float32) - 0.5
            h, w = nh, nw
        images = torch.from_numpy(np.ascontiguousarray(images_np)).permute(0, 3, 1, 2).float().div_(255.0)
        grey = images.shape[1] == 1
        if self.rgb and grey:
            images = images.expand(-1, 3, -1, -1).contiguous()
        out = {
            "images": images,
            "K": torch.from_numpy(K).float(),
            "index": torch.tensor(i, dtype=torch.int64),
            "sequence_id": torch.tensor(sid, dtype=torch.int64),
            "grey": torch.tensor(grey),
        }
        if snip.T_world_cam is not None:
            out["T_world_cam"] = torch.from_numpy(snip.T_world_cam).float()
        if depth is not None:
            out["depth_m"] = torch.from_numpy(np.ascontiguousarray(depth))[None]
        if uv is not None:
            out["sparse_depth_m"] = torch.from_numpy(splat_sparse(uv, snip.sparse_depth_m, h, w))[None]
        return out

"""Photometric consistency: true depth and pose explain a nearby frame; a 10 % pose scale does not."""

from __future__ import annotations

import numpy as np
import torch

from depthbench.geometry.rotations import invert_pose_np
from depthbench.geometry.transforms import inverse_warp, warp_depth
from depthbench.synthetic.rigs import RIGS

W, H = 188, 120  # a quarter of EuRoC's 752 x 480


def _pair_error(seq, i, j, translation_scale):
    rig = RIGS["euroc"]
    K = rig.K_at(W, H)
    a = seq.render(i, K, W, H, rig.T_body_cam, noise=False)
    b = seq.render(j, K, W, H, rig.T_body_cam, noise=False)
    T_src_tgt = invert_pose_np(b.T_world_cam) @ a.T_world_cam
    T_src_tgt[:3, 3] *= translation_scale
    tgt = torch.from_numpy(a.image.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
    src = torch.from_numpy(b.image.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
    d_t = torch.from_numpy(a.depth_m)[None, None]
    d_s = torch.from_numpy(b.depth_m)[None, None]
    T = torch.from_numpy(T_src_tgt).float()[None]
    Kt = torch.from_numpy(K).float()[None]
    warped, valid, _ = inverse_warp(src, d_t, T, Kt)
    # non-occluded: the target point's depth in the source agrees with the source depth map there
    dw = warp_depth(d_s, d_t, T, Kt)
    visible = valid & dw.valid & ((dw.z_src - dw.depth_src_sampled).abs() < 0.02 * dw.z_src)
    err = (warped - tgt).abs().mean(1, keepdim=True)
    return float(err[visible].mean()), float(visible.float().mean()), float(np.linalg.norm(T_src_tgt[:3, 3]))


def test_true_pose_explains_a_nearby_frame_and_a_scaled_one_does_not(mav_seq):
    # frames 0.3 s apart: the MAV flies in the middle of the room, the scene is metres away, and
    # a 10 % scale of one 20 Hz step would move it by a fraction of a pixel at this resolution
    gap = 6
    p = mav_seq.T_world_body[:, :3, 3]
    step = np.linalg.norm(p[gap:] - p[:-gap], axis=1)
    i = int(np.argmax(step))  # the pair with the largest baseline
    e_true, frac, baseline = _pair_error(mav_seq, i, i + gap, 1.0)
    e_scaled, _, _ = _pair_error(mav_seq, i, i + gap, 1.1)
    assert baseline > 0.02  # metres between the two views: a meaningful test
    assert frac > 0.5
    assert e_true < 0.02  # mean absolute error in [0, 1] intensity
    assert e_scaled > 1.3 * e_true

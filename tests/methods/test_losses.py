"""Each loss on hand-made inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from depthbench.methods.losses import (
    AUTOMASK_TIE_BREAK,
    disp_to_depth,
    edge_aware_smoothness,
    gradient_matching_loss,
    min_reprojection_loss,
    photometric_error,
    scale_consistency_loss,
    ssi_distillation_loss,
    ssi_normalise,
    ssi_trimmed_loss,
)


def rand(*shape, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(*shape, generator=g, dtype=torch.float64)


def test_disp_to_depth_golden():
    disp, depth = disp_to_depth(torch.tensor([0.0, 1.0, 0.5]), 0.1, 10.0)
    torch.testing.assert_close(disp, torch.tensor([0.1, 10.0, 5.05]))
    torch.testing.assert_close(depth, torch.tensor([10.0, 0.1, 1 / 5.05]))


def test_photometric_error_zero_for_identical_and_l1_part():
    x = rand(2, 3, 8, 10)
    assert photometric_error(x, x).abs().max() < 1e-12
    # a constant offset leaves SSIM's structure term but changes the means: L1 part is exactly 0.15 * 0.1
    y = torch.full((1, 1, 6, 6), 0.5, dtype=torch.float64)
    err = photometric_error(y + 0.1, y)
    c1 = 0.01**2
    ssim = (2 * 0.6 * 0.5 + c1) / (0.6**2 + 0.5**2 + c1)
    torch.testing.assert_close(err, torch.full_like(y, 0.85 * (1 - ssim) / 2 + 0.15 * 0.1))


def test_min_reprojection_picks_best_and_automasks():
    target = rand(1, 1, 6, 6, seed=1)
    good = target.clone()
    bad = rand(1, 1, 6, 6, seed=2)
    valid = torch.ones(1, 1, 6, 6, dtype=torch.bool)
    res = min_reprojection_loss(target, [bad, good], [valid, valid])
    assert res.loss.item() < 1e-12 and (res.best == 1).all()
    # an invalid warp never wins, even if its image would match
    invalid = valid.clone()
    invalid[..., :3] = False
    res = min_reprojection_loss(target, [bad, good], [valid, invalid])
    assert (res.best[..., :3] == 0).all() and res.loss.item() > 0
    # auto-mask: a static source identical to the target masks every pixel (identity wins ties only
    # when strictly better by the tie-break; here identity error 0 + 1e-5 > warp error 0 is false for good)
    res = min_reprojection_loss(target, [bad], [valid], sources=[target.clone()])
    assert not res.used.any() and res.loss.item() == 0.0
    res = min_reprojection_loss(target, [good], [valid], sources=[bad])
    assert res.used.all()
    assert AUTOMASK_TIE_BREAK == 1e-5


def test_ssi_invariance_to_scale_and_shift():
    d = rand(2, 1, 16, 16, seed=3) + 0.1
    t = d + 0.05 * rand(2, 1, 16, 16, seed=4)
    base = ssi_trimmed_loss(d, t)
    for a, b in ((3.0, 0.0), (0.5, 2.0), (7.0, -1.0)):
        torch.testing.assert_close(ssi_trimmed_loss(a * d + b, t), base)
        torch.testing.assert_close(ssi_trimmed_loss(d, a * t + b), base)
        torch.testing.assert_close(gradient_matching_loss(a * d + b, t), gradient_matching_loss(d, t))
    assert ssi_trimmed_loss(2 * t + 1, t).item() < 1e-12
    assert gradient_matching_loss(2 * t + 1, t).item() < 1e-12


def test_ssi_normalise_golden_and_trim():
    d = torch.tensor([1.0, 2.0, 3.0, 4.0, 10.0]).reshape(1, 1, 1, 5)
    mask = torch.ones_like(d, dtype=torch.bool)
    # median 3, mean |d - 3| = (2 + 1 + 0 + 1 + 7) / 5 = 2.2
    torch.testing.assert_close(ssi_normalise(d, mask), (d - 3) / 2.2)
    pred = torch.zeros(1, 1, 1, 5)
    target = torch.zeros(1, 1, 1, 5)
    pred_n = torch.tensor([0.0, 0.1, 0.2, 0.3, 5.0]).reshape(1, 1, 1, 5)
    # trimming 20 % of 5 residuals drops the largest (5.0): (0 + .1 + .2 + .3) / (2 * 5)
    loss = ssi_trimmed_loss(pred_n, target, mask, normalised=True)
    torch.testing.assert_close(loss, torch.tensor(0.6 / 10))
    assert ssi_trimmed_loss(pred, target, mask, trim=0.0, normalised=True).item() == 0.0


def test_ssi_masks_are_respected():
    t = rand(1, 1, 8, 8, seed=5)
    p = t.clone()
    p[..., 0, 0] = 100.0
    mask = torch.ones_like(t, dtype=torch.bool)
    mask[..., 0, 0] = False
    assert ssi_distillation_loss(p, t, mask).item() < 1e-12
    assert ssi_distillation_loss(p, t).item() > 0.01


def test_gradient_matching_golden():
    # residual with one step of height 1 in x at scale 0 only (4 x 4, step between columns 0 and 1)
    pred = torch.zeros(1, 1, 4, 4)
    pred[..., :, 0] = 1.0
    target = torch.zeros(1, 1, 4, 4)
    loss = gradient_matching_loss(pred, target, normalised=True, scales=1)
    torch.testing.assert_close(loss, torch.tensor(4 / 16))  # 4 rows x |1| / M = 16
    # scale 1 samples columns 0, 2: still a step of 1 in each of its 2 rows -> + 2 / 16
    loss2 = gradient_matching_loss(pred, target, normalised=True, scales=2)
    torch.testing.assert_close(loss2, torch.tensor(6 / 16))


def test_scale_consistency():
    z = rand(1, 1, 5, 5, seed=6) + 1
    valid = torch.ones_like(z, dtype=torch.bool)
    assert scale_consistency_loss(z, z.clone(), valid).item() == 0.0
    assert scale_consistency_loss(z, z.clone(), valid, mode="sc").item() == 0.0
    torch.testing.assert_close(scale_consistency_loss(z, z + 0.5, valid), torch.tensor(0.5, dtype=z.dtype))
    # sc form is scale invariant: 2z vs 3z -> 1/5 everywhere
    torch.testing.assert_close(scale_consistency_loss(2 * z, 3 * z, valid, mode="sc"), torch.tensor(0.2, dtype=z.dtype))
    valid[..., 0, :] = False
    w = z.clone()
    w[..., 0, :] += 10
    assert scale_consistency_loss(z, w, valid).item() == 0.0


def test_edge_aware_smoothness():
    image = torch.zeros(1, 3, 4, 4)
    flat = torch.ones(1, 1, 4, 4)
    assert edge_aware_smoothness(flat, image).item() == 0.0
    ramp = torch.arange(4.0).repeat(4, 1).reshape(1, 1, 4, 4) + 1  # mean 2.5, dx = 1/2.5 everywhere
    torch.testing.assert_close(edge_aware_smoothness(ramp, image), torch.tensor(0.4))
    edges = torch.zeros(1, 3, 4, 4)
    edges[..., :, 1::2] = 1.0  # |dx I| = 1 between every column pair
    torch.testing.assert_close(edge_aware_smoothness(ramp, edges), torch.tensor(0.4 * math.exp(-1)))


def test_gradcheck_losses():
    p = rand(1, 1, 6, 6, seed=7).requires_grad_()
    t = rand(1, 1, 6, 6, seed=8)
    torch.autograd.gradcheck(lambda x: gradient_matching_loss(x, t), (p,))
    torch.autograd.gradcheck(lambda x: ssi_trimmed_loss(x, t, trim=0.0), (p,))
    img = rand(1, 1, 6, 6, seed=9)
    torch.autograd.gradcheck(lambda x: photometric_error(x, img).sum(), (p,))
    torch.autograd.gradcheck(lambda x: edge_aware_smoothness(x + 1, img), (p,))


@pytest.mark.parametrize("bad", ["nope"])
def test_bad_mode(bad):
    z = torch.ones(1, 1, 2, 2)
    with pytest.raises(Exception, match="mode must be"):
        scale_consistency_loss(z, z, z.bool(), mode=bad)


def test_box_mean_equals_avg_pool():
    from depthbench.methods.losses import _box3

    x = rand(2, 3, 9, 11, seed=11)
    torch.testing.assert_close(_box3(x), torch.nn.functional.avg_pool2d(x, 3, 1))


def test_photometric_loss_is_low_for_the_true_depth_and_pose_and_grows_with_a_wrong_scale():
    # three frames 0.3 s apart (about 12 cm of baseline; the MAV flies metres from the walls) of
    # the EuRoC-like world at 128 x 192, without sensor noise (which adds the same error at any
    # depth scale)
    from dataclasses import replace

    from depthbench.methods.selfsup import photometric_terms, relative_poses
    from depthbench.synthetic.rigs import rig_for
    from depthbench.synthetic.sequence import SyntheticSequence, sequence_specs

    spec = next(s for s in sequence_specs("euroc", "tiny") if s.name == "V1_01_easy")
    seq = SyntheticSequence(replace(spec, duration_s=19 / spec.camera_rate_hz))
    rig = rig_for("euroc")
    K = rig.K_at(192, 128)
    renders = [seq.render(i, K, 192, 128, rig.T_body_cam, noise=False) for i in (2, 8, 14)]
    images = torch.stack([torch.from_numpy(r.image).permute(2, 0, 1).float() / 255 for r in renders])[None]
    T_world_cam = torch.from_numpy(np.stack([r.T_world_cam for r in renders])).float()[None]
    depth = torch.from_numpy(renders[1].depth_m)[None, None]
    T = relative_poses(T_world_cam, 1)
    Kt = torch.from_numpy(K).float()[None]
    losses = {s: photometric_terms(images, 1, depth * s, T, Kt, automask=False).loss.item() for s in (1.0, 1.1, 0.9)}
    assert losses[1.0] < 0.06
    assert losses[1.1] > 1.1 * losses[1.0] and losses[0.9] > 1.1 * losses[1.0], losses


def _sigma_head_disparity(sigma):
    from depthbench.methods.selfsup import MetricHead

    head = MetricHead(0.1, 10.0, parametrisation="sigma").double()  # a = 1, b = 0: σ = d̃ = s
    return head(sigma.view(1, 1, 1, -1))[1].flatten()


def test_sigma_head_is_linear_inside_and_keeps_a_gradient_outside():
    sigma = torch.tensor([-0.02, -0.001, 0.0, 0.5, 1.0, 1.2, -5.0, 9.0], dtype=torch.float64, requires_grad=True)
    disp = _sigma_head_disparity(sigma)
    torch.testing.assert_close(disp[2:5], torch.tensor([0.1, 5.05, 10.0], dtype=torch.float64))
    assert (disp > 0).all() and torch.isfinite(disp).all() and disp[0] < disp[1] < 0.1 and disp[5] > 10.0
    assert 1.0 / disp[6] < 2000.0  # bounded far depth: never inf
    disp.sum().backward()
    assert (sigma.grad[:6] > 0).all() and sigma.grad[6] == 0 and sigma.grad[7] == 0
    torch.autograd.gradcheck(_sigma_head_disparity,
                             (torch.tensor([-0.03, 0.4, 1.2], dtype=torch.float64, requires_grad=True),))


def test_loop_skips_non_finite_batches_and_fails_when_they_persist(tmp_path):
    from depthbench.methods.training import LoopConfig, NetworkTask, fit

    class Task(NetworkTask):
        def __init__(self, bad_steps):
            super().__init__(None, torch.nn.Linear(1, 1))
            self.bad = bad_steps

        def training_step(self, batch, step):
            y = self.nets["network"](batch["x"]).mean()
            return {"loss": y * float("nan") if step in self.bad else y}

    data = [{"x": torch.ones(1)} for _ in range(40)]
    out = fit(Task({3}), data, LoopConfig(epochs=1, batch_size=1), tmp_path, progress=False)
    assert out["skipped_non_finite"] == 1 and out["steps"] == 40
    with pytest.raises(FloatingPointError, match="non-finite loss or gradient"):
        fit(Task(set(range(5, 40))), data, LoopConfig(epochs=1, batch_size=1), tmp_path / "b", progress=False)


def test_reused_target_statistics_and_identity_error_give_the_same_bits():
    # what the grid search, the photometric limit and Monodepth2's scales reuse must not change a bit
    from depthbench.methods.losses import identity_error, ssim_loss_map, ssim_target_stats
    from depthbench.methods.selfsup import photometric_reference, photometric_terms

    x, y = rand(2, 3, 12, 16, seed=3).float(), rand(2, 3, 12, 16, seed=4).float()
    stats = ssim_target_stats(y)
    assert torch.equal(ssim_loss_map(x, y, stats), ssim_loss_map(x, y))
    # against the single five-channel pooling the loss had before the target's share was split off
    from depthbench.methods.losses import _box3

    five = _box3(torch.nn.functional.pad(torch.cat([x, y, x * x, y * y, x * y], 1), (1, 1, 1, 1), mode="reflect"))
    m_x, m_y, s_xx, s_yy, s_xy = five.split(3, 1)
    num = (2 * m_x * m_y + 0.01**2) * (2 * (s_xy - m_x * m_y) + 0.03**2)
    den = (m_x * m_x + m_y * m_y + 0.01**2) * ((s_xx - m_x * m_x) + (s_yy - m_y * m_y) + 0.03**2)
    assert torch.equal(ssim_loss_map(x, y), torch.clamp((1 - num / den) / 2, 0, 1))
    # the stacked five-channel pooling of the textbook form, per channel the same sums
    pad = torch.nn.functional.pad(torch.cat([x, y, x * x, y * y, x * y], 1), (1, 1, 1, 1), mode="reflect")
    mu_x, mu_y, xx, yy, xy = torch.nn.functional.avg_pool2d(pad, 3, 1).split(3, 1)
    assert torch.allclose(stats[0], mu_y, atol=1e-6) and torch.allclose(stats[1], yy, atol=1e-6)
    sources = [rand(2, 3, 12, 16, seed=s).float() for s in (5, 6)]
    expected = torch.minimum(photometric_error(sources[0], y), photometric_error(sources[1], y))
    assert torch.equal(identity_error(y, sources), expected)
    images = torch.stack([sources[0], y, sources[1]], 1)  # (B, S, C, H, W), target in the middle
    K = torch.tensor([[12.0, 0, 7.5], [0, 12.0, 5.5], [0, 0, 1]]).expand(2, 3, 3)
    T = [torch.eye(4).expand(2, 4, 4).clone() for _ in range(2)]
    T[0][:, 0, 3], T[1][:, 0, 3] = 0.05, -0.05
    depth = 1.0 + rand(2, 1, 12, 16, seed=7).float()
    for every_pixel in (False, True):
        plain = photometric_terms(images, 1, depth, T, K, every_pixel=every_pixel)
        ref = photometric_reference(images, 1)
        reused = photometric_terms(images, 1, depth, T, K, every_pixel=every_pixel, reference=ref)
        assert torch.equal(plain.loss, reused.loss) and torch.equal(plain.error, reused.error)
        assert torch.equal(plain.automask, reused.automask)
    assert photometric_reference(images, 1, automask=False).identity is None


def _ssi_distillation_by_gather(student, teacher, mask, trim=0.2, w_reg=0.5):
    """L_d written with the boolean gather for every image (the form before the all-valid view)."""
    from depthbench.methods.losses import gradient_matching_loss

    def normalise(d):
        out = []
        for b in range(d.shape[0]):
            v = d[b][mask[b]]
            t = v.median()
            s = (v - t).abs().mean()
            out.append((d[b] - t) / s)
        return torch.stack(out)

    s, t = normalise(student), normalise(teacher)
    losses = []
    for b in range(s.shape[0]):
        r = (s[b] - t[b])[mask[b]].abs()
        keep = max(1, int(round((1 - trim) * r.numel())))
        losses.append(torch.topk(r, keep, largest=False, sorted=False).values.sum() / (2 * r.numel()))
    return torch.stack(losses).mean() + w_reg * gradient_matching_loss(s, t, mask, normalised=True)


def test_ssi_distillation_on_all_valid_images_equals_the_gathered_form_bit_for_bit():
    from depthbench.methods.losses import ssi_distillation_loss

    g = torch.Generator().manual_seed(4)
    teacher = torch.rand(3, 1, 24, 40, generator=g) + 0.1
    teacher[0, 0, 3, :7] = teacher[0, 0, 5, :7]  # ties for the median and the top-k
    mask = teacher > 0
    mask[2, 0, :4, :9] = False  # image 2 is gathered; images 0 and 1 take the view
    base = torch.rand(3, 1, 24, 40, generator=g)
    for layout in ("contiguous", "strided"):
        s_fast = base.clone().requires_grad_(True)
        s_ref = base.clone().requires_grad_(True)
        if layout == "strided":  # a frame of a (B, S, ...) batch, as SelfTune's target frame
            fast_in = torch.stack([s_fast, s_fast], dim=1)[:, 1]
            ref_in = torch.stack([s_ref, s_ref], dim=1)[:, 1]
        else:
            fast_in, ref_in = s_fast, s_ref
        got = ssi_distillation_loss(fast_in, teacher, mask, trim=0.2, w_reg=0.5)
        want = _ssi_distillation_by_gather(ref_in, teacher, mask)
        got.backward()
        want.backward()
        assert torch.equal(got, want) and got > 0
        assert torch.equal(s_fast.grad, s_ref.grad) and s_fast.grad.abs().sum() > 0

"""The scale-recovery ladder: which part of SelfTune loses the metric scale (Table V).

Each rung is a SelfTune ablation (``--ablation ladder-A`` ...) that replaces one part with an
oracle or freezes it, on synthetic or GT-bearing data:

====  ==========================  ==========================  ==========  ===========================
rung  student                     teacher                     poses       shows
====  ==========================  ==========================  ==========  ===========================
A     frozen oracle σ = 0         none                        GT          the physical limit: the
                                                                          head alone, perfect
                                                                          structure and poses
B     frozen oracle σ = 0         none                        VIO source  what the VIO poses allow
C     frozen release student      none                        VIO source  what the student's
                                                                          structure allows
D     trained                     oracle σ ∈ {0, .05, .1, .2}  VIO source  RMSE against teacher
                                                                          quality (the full run
                                                                          is D with the release
                                                                          teacher)
====  ==========================  ==========================  ==========  ===========================

Rungs A to C train only the metric head's scale and shift (L_photo alone). ``depthbench
diagnose scale`` runs the ladder; ``depthbench report`` turns it into Table V and the figure of
RMSE against teacher quality. Every rung with an oracle is an oracle run (marked, never bold).

Also here: the data's own limit (:func:`photometric_scale_limit`, the scale of GT depth that the
photometric loss prefers), the pose source's scale error (:func:`pose_scale_vs_gt`) and a
relative network's quality (:func:`relative_quality`, the figure's x axis).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

__all__ = ["RUNGS", "LADDER_ABLATIONS", "ORACLE_SIGMAS", "rung_of", "photometric_scale_limit",
           "pose_scale_vs_gt", "relative_quality", "LIMIT_SCALES"]

#: Noise levels of rung D's oracle teachers.
ORACLE_SIGMAS = (0.0, 0.05, 0.1, 0.2)

_HEAD_ONLY = ["student.freeze=true", "loss.w_d=0", "loss.w_sm=0", "loss.w_c=0"]
_ORACLE_STUDENT = ["student.network=oracle:sigma=0", "student.checkpoint=", "student.args={}"]


def _sigma_name(sigma: float) -> str:
    return f"{sigma:g}"


#: rung -> (ablation name, config overrides, description)
RUNGS: dict[str, tuple[str, list[str], str]] = {
    "A": ("ladder-A", [*_ORACLE_STUDENT, *_HEAD_ONLY, "data.pose_source=gt", "measure_scale_limit=true"],
          "frozen oracle student (σ=0), GT poses: the physical limit"),
    "B": ("ladder-B", [*_ORACLE_STUDENT, *_HEAD_ONLY, "measure_scale_limit=true"],
          "frozen oracle student (σ=0), VIO poses"),
    "C": ("ladder-C", list(_HEAD_ONLY), "frozen release student, VIO poses"),
    **{f"D-oracle{_sigma_name(s)}": (f"ladder-D-oracle{_sigma_name(s)}",
                                     [f"teacher.network=oracle:sigma={_sigma_name(s)}", "teacher.checkpoint=",
                                      "teacher.args={}", "teacher.space=inverse"],
                                     f"trained student, oracle teacher σ={_sigma_name(s)}, VIO poses")
       for s in ORACLE_SIGMAS},
}

#: The ladder's rungs as SelfTune ablations (``--ablation ladder-A`` ...).
LADDER_ABLATIONS: dict[str, list[str]] = {name: overrides for name, overrides, _ in RUNGS.values()}


def rung_of(ablation: str) -> str | None:
    """The ladder rung an ablation is (``"A"``, ``"D-oracle0.1"`` ...), else None (``full`` too: the
    report shows it as rung ``D-release``)."""
    for rung, (name, _, _) in RUNGS.items():
        if name == ablation:
            return rung
    return None


#: Scales of GT depth at which :func:`photometric_scale_limit` evaluates the loss.
LIMIT_SCALES = tuple(round(0.90 + 0.02 * i, 2) for i in range(11))
#: Test snippets per sequence it uses.
LIMIT_SNIPPETS = 48


@torch.no_grad()
def photometric_scale_limit(test_paths: list[Path], size: tuple[int, int] | None, pose_source: str, *,
                            frame_step: int = 1, alpha: float = 0.85, every_pixel: bool = True,
                            batch: int = 8) -> dict:
    """The scale ``s*`` of GT depth at which the photometric loss is least, on the test sequences.

    L_photo (auto-masked, as trained) of ``s · GT depth`` with the ``pose_source`` poses is
    evaluated for ``s`` in :data:`LIMIT_SCALES` on up to :data:`LIMIT_SNIPPETS` snippets per
    sequence, and ``s*`` is the vertex of the parabola through the least value and its
    neighbours. A head that minimises the loss perfectly predicts ``s* · GT``: its median ratio
    GT / prediction is ``1 / s*`` (``ratio_limit``), the best the data allow.

    Returns:
        ``{"pose_source", "scales", "losses", "s_star", "at_grid_edge", "ratio_limit", "sharpness"}``
        with ``sharpness`` = L(1.1) / L(1.0) (how strongly the loss pins the scale) and
        ``at_grid_edge`` "upper" / "lower" when the least loss is at an end of the grid (the
        optimum lies beyond it: ``ratio_limit`` is then only a bound), else None.
    """
    from depthbench.datasets.format import Sequence
    from depthbench.datasets.loader import SnippetDataset
    from depthbench.methods.selfsup import photometric_reference, photometric_terms, relative_poses

    scales = np.array(LIMIT_SCALES)
    totals = np.zeros(len(scales))
    count = 0
    used = pose_source
    for path in test_paths:
        seq = Sequence(path)
        source = pose_source if pose_source in seq.pose_sources else "gt"
        used = source
        ds = SnippetDataset([path], offsets=(-frame_step, 0, frame_step), pose_source=source, size=size,
                            with_depth=True)
        if len(ds) == 0:
            continue
        idx = np.linspace(0, len(ds) - 1, min(LIMIT_SNIPPETS, len(ds))).round().astype(int)
        for start in range(0, len(idx), batch):
            items = [ds[int(k)] for k in idx[start:start + batch]]
            images = torch.stack([it["images"] for it in items])
            K = torch.stack([it["K"] for it in items])
            T = relative_poses(torch.stack([it["T_world_cam"] for it in items]), 1)
            gt = torch.stack([it["depth_m"] for it in items])
            grey = all(bool(it.get("grey", False)) for it in items)
            reference = photometric_reference(images, 1, alpha=alpha, grey=grey)  # the same for every scale
            for j, s in enumerate(scales):
                loss = photometric_terms(images, 1, gt * float(s), T, K, alpha=alpha, grey=grey,
                                         every_pixel=every_pixel, reference=reference).loss
                totals[j] += float(loss) * len(items)
            count += len(items)
    losses = totals / max(count, 1)
    best = int(np.argmin(losses))
    k = int(np.clip(best, 1, len(scales) - 2))
    y0, y1, y2 = losses[k - 1:k + 2]
    h = scales[1] - scales[0]
    den = y0 - 2 * y1 + y2
    s_star = float(scales[k] + (0.5 * h * (y0 - y2) / den if den > 0 else 0.0))
    s_star = float(np.clip(s_star, scales[0], scales[-1]))
    one = int(np.argmin(np.abs(scales - 1.0)))
    sharp = int(np.argmin(np.abs(scales - 1.1)))
    # the least loss at an end of the grid: the optimum lies beyond it, s_star is only a bound
    edge = "upper" if best == len(scales) - 1 else "lower" if best == 0 else None
    return {"pose_source": used, "scales": scales.tolist(), "losses": losses.tolist(), "s_star": s_star,
            "at_grid_edge": edge,
            "ratio_limit": 1.0 / s_star, "sharpness": float(losses[sharp] / losses[one]) if losses[one] > 0 else None}


def pose_scale_vs_gt(paths: list[Path], pose_source: str, *, step: int = 10) -> dict | None:
    """How the pose source's metric scale compares with GT: the summed length of its relative
    translations between frames 0, step, 2 step, ... divided by GT's (1 = right scale), over the
    pairs where both sources' poses are finite. None when the source is GT or a file lacks it."""
    from depthbench.datasets.format import Sequence

    if pose_source == "gt":
        return None
    lengths = {pose_source: 0.0, "gt": 0.0}
    for path in paths:
        seq = Sequence(path)
        if pose_source not in seq.pose_sources or "gt" not in seq.pose_sources:
            return None
        poses = {name: seq.poses(name) for name in lengths}
        ok = np.all([np.isfinite(T).all(axis=(1, 2)) for T in poses.values()], axis=0)
        i = np.arange(0, len(ok) - step, step)
        i = i[ok[i] & ok[i + step]]
        for name, T in poses.items():
            rel = np.linalg.solve(T[i], T[i + step])  # inv(T_i) @ T_{i+step}
            lengths[name] += float(np.linalg.norm(rel[:, :3, 3], axis=1).sum())
    den = lengths["gt"]
    return {"pose_source": pose_source, "scale": lengths[pose_source] / den if den > 0 else None, "step_frames": step}


@torch.no_grad()
def relative_quality(net, test_paths: list[Path], size: tuple[int, int] | None, net_size: tuple[int, int], *,
                     space: str = "inverse", frames: int = 32, device="cpu") -> dict:
    """Zero-shot quality of a relative network on the test frames: mean AbsRel and δ1 after the
    least-squares scale and shift in inverse depth (``lsq-inv``, MiDaS's alignment; ``median``
    for a depth-space network), over up to ``frames`` frames spread over the test sequences."""
    from depthbench.datasets.format import Sequence
    from depthbench.datasets.loader import SnippetDataset
    from depthbench.methods.selfsup import needs_gt_depth, relative_inverse, resize_images
    from depthbench.metrics.depth import depth_metrics
    from depthbench.metrics.protocol import protocol_for

    scaling = "lsq-inv" if space == "inverse" else "median"
    per_seq = max(1, frames // max(1, len(test_paths)))
    values: dict[str, list[float]] = {"abs_rel": [], "a1": []}
    oracle = needs_gt_depth(net)
    for path in test_paths:
        seq = Sequence(path)
        if not seq.has_depth:
            continue
        idx = np.linspace(0, seq.num_frames - 1, min(per_seq, seq.num_frames)).round().astype(int)
        ds = SnippetDataset([path], offsets=(0,), size=size, candidates=[idx], with_depth=True)
        for k in range(len(ds)):
            item = ds[k]
            img = item["images"].to(device)
            gt = item["depth_m"][None].to(device)
            working = tuple(img.shape[-2:])
            pred = relative_inverse(net, img, working if oracle else tuple(net_size), gt_depth_m=gt)
            pred = resize_images(pred.float(), working)[:, 0].double().cpu()
            m = depth_metrics(pred, gt[:, 0].double().cpu(), protocol_for(seq.dataset, scaling=scaling),
                              pred_inverse=space == "inverse")
            for key in values:
                values[key].extend(m[key].tolist())
    return {"scaling": scaling, "frames": len(values["abs_rel"]),
            **{key: float(np.nanmean(v)) if v else None for key, v in values.items()}}

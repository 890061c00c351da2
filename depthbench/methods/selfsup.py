"""Pieces of self-supervision on given poses, shared by SelfTune and the baselines.

- :class:`MetricHead`: relative inverse depth -> normalised inverse depth d̃ (frozen min-max
  statistics or per image) -> learnable global affine -> ρ (monodepth2's ``disp_to_depth``).
- :func:`relative_poses`: T_src_tgt for every source frame of a snippet from T_world_cam.
- :func:`photometric_terms`: warps, minimum reprojection with auto-masking.
- :func:`consistency_term`: SelfTune's L_c averaged over the source frames.
- pretrained network resolution (``release:NAME`` checkpoints depthbench ships, ``official:NAME``
  upstream files in the cache, paths) and loading (:func:`load_network`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from depthbench.core.errors import ConfigError, InputError
from depthbench.geometry.transforms import inverse_warp, invert_pose, warp_depth
from depthbench.methods.losses import (
    ReprojectionResult,
    identity_error,
    min_reprojection_loss,
    scale_consistency_loss,
    ssim_target_stats,
)
from depthbench.methods.networks.official import OFFICIAL_PREFIX, official_checkpoint, official_for_filename

__all__ = [
    "soft_clamp",
    "HEADS",
    "needs_gt_depth",
    "relative_inverse",
    "search_head_affine",
    "is_grey",
    "MetricHead",
    "relative_poses",
    "photometric_terms",
    "photometric_reference",
    "PhotometricReference",
    "consistency_term",
    "resize_images",
    "resolve_checkpoint",
    "load_network",
    "RELEASE_DIR",
]

#: Where the committed release checkpoints live (``release:<name>`` resolves to ``<name>.pt`` here).
RELEASE_DIR = Path(__file__).resolve().parent / "pretrained"


def resolve_checkpoint(spec: str, key: str = "checkpoint") -> Path | None:
    """Where the weights of a checkpoint spec are.

    Args:
        spec: ``""`` (random initialisation: None), ``release:NAME`` (a network depthbench ships,
            ``depthbench/methods/pretrained/NAME.pt``, or the cache's), ``official:NAME`` (an
            official file by its official name, in ``$DEPTHBENCH_CACHE/pretrained/``; see
            :mod:`depthbench.methods.networks.official`) or a file path.
        key: the config key that holds ``spec`` (named in the error for a missing official file).
    Raises:
        InputError: the file does not exist (for an official file: one line naming the file, the
            project that publishes it and where to put it).
        ConfigError: an unknown official name.
    """
    if not spec:
        return None
    from depthbench.methods.pretrain_teacher import default_cache_dir

    if spec.startswith("release:"):
        name = spec.split(":", 1)[1]
        for candidate in (RELEASE_DIR / f"{name}.pt", default_cache_dir() / "pretrained" / f"{name}.pt"):
            if candidate.exists():
                return candidate
        raise InputError(RELEASE_DIR / f"{name}.pt", f"no {name} checkpoint (committed or cached); "
                                                     "regenerate it with 'make teacher'")
    if spec.startswith(OFFICIAL_PREFIX):
        official = official_checkpoint(spec)
        folder = default_cache_dir() / "pretrained"
        path = folder / official.filename
        if not path.is_file():
            raise InputError(path, f"missing official checkpoint {official.filename} ({official.model}), "
                                   f"published by {official.project}; put it in $DEPTHBENCH_CACHE/pretrained/ "
                                   f"(here {folder}/) or pass --set {key}=PATH")
        return path
    path = Path(spec)
    if not path.exists():
        raise InputError(path, "no such checkpoint")
    return path


def load_network(name: str, checkpoint: str, args: dict | None = None, *, key: str = "checkpoint",
                 space: str | None = None) -> nn.Module:
    """Build network ``name`` and load ``checkpoint`` (see :func:`resolve_checkpoint`).

    Args:
        name: registry name or ``hf:<dir>`` (whose weights are in the directory: ``checkpoint``
            must then be empty).
        checkpoint: the checkpoint spec.
        args: constructor arguments (for random initialisation, and for files that do not carry
            them; an official file's own arguments come first).
        key: the config key of ``checkpoint``, for error messages (e.g. ``teacher.checkpoint``).
        space: what the config expects the network to output (``inverse`` or ``depth``); a
            network whose architecture predicts the other raises a ConfigError.
    Raises:
        ConfigError: an official file for another network, a checkpoint for an ``hf:`` network,
            or an output space that does not match.
    """
    from depthbench.methods.networks import build_network, load_pretrained
    from depthbench.methods.networks.registry import HF_PREFIX

    group = key.rsplit(".", 1)[0] if "." in key else ""
    if name.startswith(HF_PREFIX) and checkpoint:
        raise ConfigError(f"{key}={checkpoint!r}: a {HF_PREFIX}<dir> network loads its weights from its "
                          f"directory; leave {key} empty")
    official = official_checkpoint(checkpoint) if checkpoint.startswith(OFFICIAL_PREFIX) else None
    if official is not None and official.network != name:
        raise ConfigError(f"{key}={checkpoint} is the {official.model} file for network {official.network!r}, "
                          f"not {name!r}; set {group + '.' if group else ''}network={official.network}")
    path = resolve_checkpoint(checkpoint, key)
    if path is None:
        net = build_network(name, **(args or {}))
    else:
        if official is None:
            official = official_for_filename(path.name)
            official = official if official is not None and official.network == name else None
        net = load_pretrained(name, path, args={**(official.args if official else {}), **(args or {})})
    fixed = getattr(net, "output_space", None)
    if space is not None and fixed is not None and fixed != space:
        raise ConfigError(f"{group + '.' if group else ''}space={space}, but network {name!r} predicts "
                          f"{'inverse depth' if fixed == 'inverse' else 'depth'}; set "
                          f"{group + '.' if group else ''}space={fixed}")
    return net


def resize_images(x: Tensor, size: tuple[int, int]) -> Tensor:
    """(B, C, H, W) -> (B, C, h, w) bilinear with antialiasing (no-op at the same size)."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=tuple(size), mode="bilinear", align_corners=False, antialias=True)


def is_grey(batch: dict) -> bool:
    """True when every image of the batch is a grey image replicated to three channels."""
    flag = batch.get("grey")
    return bool(flag.all()) if flag is not None else False


#: How far outside [0, 1] σ may go in the ``sigma`` head (beyond, it is clamped): far enough for
#: depths of ~1000 m and ~0.01 m, near enough that nothing overflows.
SIGMA_RANGE = (-0.05, 1.5)
#: How far :func:`soft_clamp` continues below and above its range, in units of the end value
#: (``lo · e^-5`` ... ``hi · e^3``): a gradient everywhere, no overflow.
SOFT_EXPONENTS = (-5.0, 3.0)
#: The metric head's parametrisations (:class:`MetricHead`).
HEADS = ("inverse-affine", "sigma")


def soft_clamp(x: Tensor, lo: float, hi: float) -> Tensor:
    """``x`` on [lo, hi], continued below ``lo`` by ``lo · exp((x - lo) / lo)`` and above ``hi``
    by ``hi · exp((x - hi) / hi)``: the same value and slope at the ends, positive, smooth, with a
    gradient everywhere (the exponents are limited to :data:`SOFT_EXPONENTS`).

    Args:
        x: any shape, unbounded (e.g. a disparity in 1/m).
        lo, hi: the range, 0 < lo < hi.
    Returns:
        positive, finite, same shape and dtype.
    """
    e_lo, e_hi = SOFT_EXPONENTS
    low = lo * torch.exp(((x - lo) / lo).clamp(e_lo, 0.0))
    high = hi * torch.exp(((x - hi) / hi).clamp(0.0, e_hi))
    return torch.where(x < lo, low, torch.where(x > hi, high, x))


class MetricHead(nn.Module):
    """Relative inverse depth -> metric depth through fixed normalisation and a learnable affine.

    ``d̃ = (s - lo) / (hi - lo)`` with ``lo, hi`` either frozen statistics (robust quantiles of
    the pretrained network's output over the training split, set once by :meth:`set_statistics`)
    or, with ``per_image``, each image's own min and max (the paper's literal normalisation,
    which removes all scale). Then, with learnable ``a, b``:

    - ``inverse-affine`` (default): ``disp = e^a · (d̃ + b)`` 1/m. ``e^a`` is the metric scale
      itself (depth scales by ``e^-a``) and ``b`` the relative shift, so the two are nearly
      decoupled and a step in ``a`` is a relative step in scale at every scale.
    - ``sigma``: the paper's ``disp_to_depth(a · d̃ + b)``, ``disp = min_disp + (max_disp -
      min_disp) · σ``: here scale and shift are entangled with the depth range (at ``a = 1,
      b = 0`` the depths span [min_depth, max_depth] whatever the scene).

    In training the disparity is kept in [1/max_depth, 1/min_depth] by a smooth continuation
    (:func:`soft_clamp`; a hard clamp would leave every pixel pushed past an end with no gradient
    to bring it back); at inference (``clamp=True``) it is clamped hard, so predictions never
    leave [min_depth_m, max_depth_m].

    Args:
        min_depth_m, max_depth_m: the range of the depth.
        per_image: per-image min-max instead of frozen statistics.
        learn_affine: make ``a, b`` trainable (else fixed at their initial values).
        parametrisation: one of :data:`HEADS`.
    """

    def __init__(self, min_depth_m: float, max_depth_m: float, *, per_image: bool = False, learn_affine: bool = True,
                 parametrisation: str = "inverse-affine"):
        super().__init__()
        if parametrisation not in HEADS:
            raise ConfigError(f"metric head {parametrisation!r}: expected one of {', '.join(HEADS)}")
        self.min_depth_m, self.max_depth_m, self.per_image = float(min_depth_m), float(max_depth_m), per_image
        self.parametrisation = parametrisation
        # initially both span the same disparities: [0, 1/min_depth] for d̃ in [0, 1]
        a0 = 1.0 if parametrisation == "sigma" else math.log(1.0 / self.min_depth_m)
        self.a = nn.Parameter(torch.full((), a0), requires_grad=learn_affine)
        self.b = nn.Parameter(torch.zeros(()), requires_grad=learn_affine)
        self.register_buffer("stat_lo", torch.zeros(()))
        self.register_buffer("stat_hi", torch.ones(()))

    @property
    def disp_range(self) -> tuple[float, float]:
        """(1 / max_depth_m, 1 / min_depth_m)."""
        return 1.0 / self.max_depth_m, 1.0 / self.min_depth_m

    def set_statistics(self, lo: float, hi: float) -> None:
        """Freeze the normalisation statistics (hi > lo)."""
        if not hi > lo:
            raise ValueError(f"normalisation statistics need hi > lo, got {lo}, {hi}")
        self.stat_lo.fill_(lo)
        self.stat_hi.fill_(hi)

    @torch.no_grad()
    def set_affine(self, a: float, b: float) -> None:
        """Set the affine parameters (e.g. from :func:`search_head_affine`)."""
        self.a.fill_(a)
        self.b.fill_(b)

    def describe(self) -> dict:
        """The head's state, for run summaries: parametrisation, statistics, ``a``, ``b`` and, for
        ``inverse-affine``, the disparity scale ``e^a``."""
        out = {"head": self.parametrisation, "stat_lo": float(self.stat_lo), "stat_hi": float(self.stat_hi),
               "a": float(self.a.detach()), "b": float(self.b.detach())}
        if self.parametrisation == "inverse-affine":
            out["disp_scale"] = float(torch.exp(self.a.detach()))
        return out

    def normalise(self, s: Tensor) -> Tensor:
        """(B, 1, H, W) relative inverse depth -> d̃ (B, 1, H, W)."""
        if self.per_image:
            lo = s.amin(dim=(1, 2, 3), keepdim=True)
            hi = s.amax(dim=(1, 2, 3), keepdim=True)
            span = torch.where(hi > lo, hi - lo, torch.ones_like(hi))
            return (s - lo) / span
        return (s - self.stat_lo) / (self.stat_hi - self.stat_lo)

    def raw_disparity(self, d: Tensor, a: Tensor, b: Tensor) -> Tensor:
        """The disparity (1/m) of normalised ``d`` under affine ``a, b`` before any clamp
        (broadcasting: ``a, b`` may be (G, 1, 1, 1) for a batch of candidate affines)."""
        lo, hi = self.disp_range
        if self.parametrisation == "sigma":
            return lo + (hi - lo) * (a * d + b).clamp(*SIGMA_RANGE)
        return torch.exp(a) * (d + b)

    def forward(self, s: Tensor, *, clamp: bool = False) -> tuple[Tensor, Tensor, Tensor]:
        """(B, 1, H, W) relative inverse depth -> (d̃, disp 1/m, depth_m), each (B, 1, H, W).

        Args:
            clamp: clamp hard to the depth range (inference); else the smooth continuation.
        """
        d = self.normalise(s)
        x = self.raw_disparity(d, self.a, self.b)
        lo, hi = self.disp_range
        disp = x.clamp(lo, hi) if clamp else soft_clamp(x, lo, hi)
        return d, disp, 1.0 / disp


def needs_gt_depth(net: nn.Module | None) -> bool:
    """True when ``net`` (or the module a DDP / autocast wrapper holds) is an oracle that reads GT depth."""
    from depthbench.methods.training import unwrap

    return net is not None and bool(getattr(unwrap(net), "needs_gt_depth", False))


def relative_inverse(net: nn.Module, images: Tensor, size: tuple[int, int], *,
                     gt_depth_m: Tensor | None = None) -> Tensor:
    """A relative network's output for ``images`` seen at ``size``.

    Args:
        images: (B, 3, H, W) float RGB in [0, 1].
        size: (h, w) the network's input size.
        gt_depth_m: (B, 1, H', W') float32 GT depth in metres, 0 = invalid: given to an oracle
            network (:func:`needs_gt_depth`), required for one, ignored by the others.
    Returns:
        (B, 1, h, w) relative inverse depth (or depth, for a depth-space network).
    """
    x = resize_images(images, size)
    if needs_gt_depth(net):
        if gt_depth_m is None:
            raise ConfigError("an oracle network needs the frames' GT depth, which these data do not provide")
        return net(x, gt_depth_m=gt_depth_m)
    return net(x)


#: Disparity scales ``e^a`` and shifts ``b`` tried first by :func:`search_head_affine`: scales
#: from 0.02 to 20 1/m (median depths of ~100 m down to ~0.1 m), shifts from none to a
#: near-constant disparity.
SEARCH_SCALES = tuple(float(x) for x in torch.logspace(math.log10(0.02), math.log10(20.0), 10).tolist())
SEARCH_SHIFTS = (0.0, 0.1, 0.4, 1.5)
#: Refinement levels after the grid, each trying 5 scales x 3 shifts around the best so far with
#: half the previous steps.
SEARCH_LEVELS = 4


@torch.no_grad()
def search_head_affine(head: MetricHead, batches: list[dict], photometric) -> dict:
    """Set an ``inverse-affine`` head's ``a, b`` to the grid point of least photometric loss.

    Gradient descent from an arbitrary start finds the metric scale slowly, and a wrong start
    can settle where the photometric loss is flat (everything at the far bound). The loss as a
    function of ``(a, b)`` is cheap to evaluate on a few training snippets: a coarse grid
    (:data:`SEARCH_SCALES` x :data:`SEARCH_SHIFTS`) then :data:`SEARCH_LEVELS` finer grids around
    the best point.

    Args:
        head: the metric head (statistics already set), ``inverse-affine``.
        batches: training batches, each with ``"d_tilde"`` (B, 1, H, W) the normalised student
            output of the target frame, and what ``photometric`` reads.
        photometric: ``(batch, depth_m (B, 1, H, W)) -> scalar loss``.
    Returns:
        ``{"a", "b", "disp_scale", "loss", "evaluations"}`` of the chosen point (also set).
    """
    if head.parametrisation != "inverse-affine":
        raise ConfigError("norm.search needs norm.head=inverse-affine")
    lo, hi = head.disp_range

    def loss_of(a: float, b: float) -> float:
        total = 0.0
        at, bt = torch.tensor(a), torch.tensor(b)
        for batch in batches:
            disp = head.raw_disparity(batch["d_tilde"], at, bt).clamp(lo, hi)
            total += float(photometric(batch, 1.0 / disp))
        return total / len(batches)

    seen: dict[tuple[float, float], float] = {}

    def evaluate(points):
        for p in points:
            key = (round(p[0], 9), round(p[1], 9))
            if key not in seen:
                seen[key] = loss_of(*key)
        return min(seen, key=seen.get)

    best = evaluate([(math.log(sc), sh) for sc in SEARCH_SCALES for sh in SEARCH_SHIFTS])
    step_a = math.log(SEARCH_SCALES[1] / SEARCH_SCALES[0]) / 2
    step_b = 0.1
    for _ in range(SEARCH_LEVELS):
        a0, b0 = best
        best = evaluate([(a0 + i * step_a, max(0.0, b0 + j * step_b)) for i in range(-2, 3) for j in range(-1, 2)])
        step_a, step_b = step_a / 2, step_b / 2
    head.set_affine(*best)
    return {"a": best[0], "b": best[1], "disp_scale": math.exp(best[0]), "loss": seen[best],
            "evaluations": len(seen)}


def relative_poses(T_world_cam: Tensor, ref: int) -> list[Tensor]:
    """T_src_tgt = inv(T_world_src) @ T_world_tgt for each non-reference frame of a snippet.

    Args:
        T_world_cam: (B, S, 4, 4) float poses of the snippet's frames.
        ref: index of the target frame.
    Returns:
        S - 1 tensors (B, 4, 4), in snippet order without the target.
    """
    tgt = T_world_cam[:, ref]
    return [invert_pose(T_world_cam[:, j]) @ tgt for j in range(T_world_cam.shape[1]) if j != ref]


@dataclass(frozen=True)
class PhotometricReference:
    """What :func:`photometric_terms` computes from the images alone (not from depth), kept
    when one snippet is scored with many depths (the head's grid search, the photometric limit).

    Attributes:
        target_stats: :func:`~depthbench.methods.losses.ssim_target_stats` of the target frame.
        identity: (B, 1, H, W) :func:`~depthbench.methods.losses.identity_error` of the sources,
            None without auto-masking.
    """

    target_stats: tuple[Tensor, Tensor]
    identity: Tensor | None


def _snippet_frames(images: Tensor, ref: int, grey: bool) -> tuple[Tensor, list[Tensor]]:
    if grey:
        images = images[:, :, :1]  # grey replicated to RGB: one channel carries all of it
    return images[:, ref], [images[:, j] for j in range(images.shape[1]) if j != ref]


@torch.no_grad()
def photometric_reference(images: Tensor, ref: int, *, automask: bool = True, alpha: float = 0.85,
                          grey: bool = False) -> PhotometricReference:
    """The depth-independent part of :func:`photometric_terms` for these images (same arguments)."""
    target, sources = _snippet_frames(images, ref, grey)
    stats = ssim_target_stats(target)
    return PhotometricReference(stats, identity_error(target, sources, alpha, stats) if automask else None)


def photometric_terms(images: Tensor, ref: int, depth_t: Tensor, T_src_tgt: list[Tensor], K: Tensor, *,
                      automask: bool = True, alpha: float = 0.85, grey: bool = False,
                      every_pixel: bool = False, reference: PhotometricReference | None = None
                      ) -> ReprojectionResult:
    """Minimum reprojection error of the target over its source frames (monodepth2's L_photo).

    Args:
        images: (B, S, C, H, W) float in [0, 1].
        ref: target index in S.
        depth_t: (B, 1, H, W) predicted target depth, metres.
        T_src_tgt: S - 1 (B, 4, 4) poses from :func:`relative_poses`.
        K: (B, 3, 3) intrinsics for H x W.
        grey: the channels are copies of one grey channel (``SnippetDataset``'s ``"grey"`` flag):
            the error is computed on one of them, the same value three times faster.
        every_pixel: monodepth2's mean over every pixel (see
            :func:`~depthbench.methods.losses.min_reprojection_loss`).
        reference: :func:`photometric_reference` of the same images and options, if computed
            (the same result, without recomputing the target's SSIM statistics and the identity
            error).
    """
    target, sources = _snippet_frames(images, ref, grey)
    warped, valid = [], []
    for src, T in zip(sources, T_src_tgt):
        w, v, _ = inverse_warp(src, depth_t, T, K)
        warped.append(w)
        valid.append(v)
    return min_reprojection_loss(target, warped, valid, sources if automask else None, alpha=alpha,
                                 every_pixel=every_pixel,
                                 target_stats=None if reference is None else reference.target_stats,
                                 identity=None if reference is None else reference.identity)


def consistency_term(depth_t: Tensor, depth_sources: list[Tensor], T_src_tgt: list[Tensor], K: Tensor,
                     mask: Tensor, *, mode: str = "l1") -> Tensor:
    """SelfTune's L_c: |d_{t→t'} − d̂_{t'}| over matched, in-bounds, not auto-masked pixels,
    averaged over the source frames.

    Args:
        depth_t: (B, 1, H, W) target depth, metres.
        depth_sources: S - 1 source depths (B, 1, H, W), metres.
        T_src_tgt: matching poses.
        mask: (B, 1, H, W) bool, pixels allowed (e.g. the auto-mask).
    """
    terms = []
    for depth_s, T in zip(depth_sources, T_src_tgt):
        dw = warp_depth(depth_s, depth_t, T, K)
        terms.append(scale_consistency_loss(dw.z_src, dw.depth_src_sampled, dw.valid & mask, mode=mode))
    return torch.stack(terms).mean()

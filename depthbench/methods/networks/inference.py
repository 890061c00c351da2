"""The inference path of the depth networks: batch norm folded, channels_last, inference mode.

:func:`inference_network` returns an inference copy of a network: a deep copy in eval mode whose
batch-norm layers are folded into the convolutions that feed them (``W' = W * g / sqrt(v + eps)``
per output channel, ``b' = (b - m) * g / sqrt(v + eps) + beta``, computed in float64 and cast
back), without gradients, its weights in ``channels_last`` memory format. The original network is
left untouched. Its outputs equal the eval-mode network's to float rounding: the copy is
checked on a probe image when it is built. The copy's TF-'SAME' convolutions
(:class:`~depthbench.methods.networks.layers.Conv2dSame`, in EfficientNet) also pad inside the
convolution and crop instead of padding a copy of their input (``pad_by_cropping``; the same
values). Both rewrites are abandoned (the copy keeps its batch norms and padded copies) if the
largest difference on the probe exceeds :data:`FOLD_TOLERANCE` of the output's largest magnitude.

Which convolution feeds which batch norm is read from one probe forward with hooks: a batch
norm is folded when its input is the very tensor a ``Conv2d`` returned, unmodified since (an
in-place operation in between bumps its version and prevents the fold), and the pair is the
same on every call of either module.

:meth:`~depthbench.methods.networks.base.DepthNetwork.forward` uses an inference copy by itself
when the network is in eval mode and called under :func:`torch.inference_mode`; the copy is
cached on the network and rebuilt when a parameter or buffer changes (a training step, a
``load_state_dict``, a move to another device). Training and ``torch.no_grad`` calls keep the
plain forward, so training numerics do not change.

``inference_network(net, jit=True)`` wraps the copy in a :class:`TracedInference`: one
TorchScript graph per input shape (trace, ``torch.jit.freeze``, ``torch.jit.optimize_for_inference``),
used only where it equals the eval network to :data:`FOLD_TOLERANCE` on its first input, the
eager copy otherwise. It is opt-in: on midas_small it measured no faster than the eager copy.

:func:`inference_threads` is the number of CPU cores this process may run on
(``os.sched_getaffinity``); :func:`set_inference_threads` gives torch that many threads
(unless ``OMP_NUM_THREADS`` is set).
"""

from __future__ import annotations

import copy
import os
import warnings
import weakref

import torch
from torch import nn

from depthbench.methods.networks.layers import Conv2dSame

__all__ = ["inference_network", "fold_batchnorm", "inference_threads", "set_inference_threads",
           "max_relative_difference", "FOLD_TOLERANCE", "TracedInference"]

#: Largest accepted difference between a folded copy and the eval-mode network on the probe
#: image, relative to the largest output magnitude.
FOLD_TOLERANCE = 1e-5


def inference_threads() -> int:
    """Number of CPU cores this process may run on (``os.sched_getaffinity``; ``os.cpu_count`` elsewhere)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def set_inference_threads() -> int:
    """Give torch one intra-op thread per available core; returns torch's thread count.

    An explicit ``OMP_NUM_THREADS`` in the environment is respected (nothing is changed).
    """
    if os.environ.get("OMP_NUM_THREADS"):
        return torch.get_num_threads()
    n = inference_threads()
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    return n


def max_relative_difference(a: torch.Tensor, b: torch.Tensor) -> float:
    """``max |a - b| / max |b|`` (0 when both are all zero), computed in float64.

    Args:
        a, b: tensors of one shape (any dtype); ``b`` is the reference.
    """
    a, b = a.detach().double(), b.detach().double()
    scale = b.abs().max().item()
    diff = (a - b).abs().max().item()
    return diff / scale if scale > 0 else diff


def _conv_bn_pairs(net: nn.Module, probe: torch.Tensor) -> list[tuple[nn.Conv2d, nn.BatchNorm2d]]:
    """(conv, batch norm) pairs of ``net`` where the batch norm reads the conv's untouched output."""
    outputs: dict[int, tuple[nn.Module, torch.Tensor, int]] = {}
    seen: dict[nn.Module, set] = {}
    handles = []

    def after_conv(module, args, output):
        if isinstance(output, torch.Tensor):
            outputs[id(output)] = (module, output, output._version)  # keeps the tensor alive: ids stay unique

    def before_bn(module, args):
        x = args[0] if args else None
        hit = outputs.get(id(x)) if isinstance(x, torch.Tensor) else None
        ok = hit is not None and hit[1] is x and hit[2] == x._version
        seen.setdefault(module, set()).add(hit[0] if ok else None)

    for m in net.modules():
        if isinstance(m, nn.Conv2d):
            handles.append(m.register_forward_hook(after_conv))
        elif isinstance(m, nn.BatchNorm2d):
            handles.append(m.register_forward_pre_hook(before_bn))
    try:
        net(probe)
    finally:
        for h in handles:
            h.remove()
    pairs, used = [], {}
    for bn, convs in seen.items():
        if len(convs) == 1 and None not in convs:
            conv = next(iter(convs))
            used.setdefault(conv, []).append(bn)
    for conv, bns in used.items():
        bn = bns[0]
        if len(bns) == 1 and bn.running_mean is not None and conv.out_channels == bn.num_features:
            pairs.append((conv, bn))
    return pairs


def fold_batchnorm(net: nn.Module, probe: torch.Tensor) -> int:
    """Fold, in place, every batch norm of ``net`` (in eval mode) into the convolution feeding it.

    Args:
        net: the module (changed in place: each folded batch norm becomes ``nn.Identity``).
        probe: an input ``net(probe)`` accepts, used to find the conv → batch-norm pairs.
    Returns:
        the number of batch norms folded.
    """
    pairs = _conv_bn_pairs(net, probe)
    parents = {}
    for parent in net.modules():
        for name, child in parent.named_children():
            parents[id(child)] = (parent, name)
    with torch.no_grad():
        for conv, bn in pairs:
            w = conv.weight.double()
            scale = bn.weight.double() if bn.weight is not None else torch.ones_like(bn.running_var.double())
            scale = scale / torch.sqrt(bn.running_var.double() + bn.eps)
            shift = bn.bias.double() if bn.bias is not None else torch.zeros_like(scale)
            bias = conv.bias.double() if conv.bias is not None else torch.zeros_like(scale)
            conv.weight.copy_((w * scale.view(-1, 1, 1, 1)).to(conv.weight.dtype))
            new_bias = ((bias - bn.running_mean.double()) * scale + shift).to(conv.weight.dtype)
            if conv.bias is None:
                conv.bias = nn.Parameter(new_bias, requires_grad=False)
            else:
                conv.bias.copy_(new_bias)
            parent, name = parents[id(bn)]
            setattr(parent, name, nn.Identity())
    return len(pairs)


def _probe(net: nn.Module) -> torch.Tensor:
    """A (1, 3, s, s) probe image in [0, 1] of the smallest size ``net`` surely accepts (seed 0)."""
    multiple = int(getattr(net, "multiple_of", 32))
    size = max(64, int(getattr(net, "min_size", 32)))
    size = -(-size // multiple) * multiple
    p = next(iter(net.parameters()), None)
    dtype = p.dtype if p is not None and p.dtype.is_floating_point else torch.float32
    device = p.device if p is not None else torch.device("cpu")
    image = torch.rand(1, 3, size, size, generator=torch.Generator().manual_seed(0))
    return image.to(device=device, dtype=dtype)


def inference_network(net: nn.Module, *, fold: bool = True, channels_last: bool = True,
                      jit: bool = False) -> nn.Module:
    """An inference copy of ``net`` (see the module docstring); ``net`` itself is not changed.

    Args:
        net: a depth network (any ``nn.Module`` taking a (B, 3, H, W) image).
        fold: fold batch norms into the preceding convolutions.
        channels_last: store the 4-D weights in ``torch.channels_last`` memory format.
        jit: wrap the copy in a :class:`TracedInference` (TorchScript trace, freeze and
            ``optimize_for_inference`` per input shape, checked against ``net``).
    Returns:
        the copy, in eval mode, without gradients; call it under :func:`torch.inference_mode`
        (with its input in ``channels_last`` for the fastest convolutions).
    """
    cache = net.__dict__.pop("_inference_cache", None)
    try:
        fused = copy.deepcopy(net)
    finally:
        if cache is not None:
            net.__dict__["_inference_cache"] = cache
    fused.eval()
    fused.requires_grad_(False)
    fused.__dict__["_is_inference_copy"] = True
    fold = fold and any(isinstance(m, nn.BatchNorm2d) for m in fused.modules())
    same = [name for name, m in fused.named_modules() if isinstance(m, Conv2dSame)]
    if fold or same:
        probe = _probe(fused)
        with torch.no_grad():
            reference = _as_tensor(fused(probe))
            rewritten = copy.deepcopy(fused)
            for name in same:
                rewritten.get_submodule(name).pad_by_cropping = True
            folded = fold_batchnorm(rewritten, probe) if fold else 0
            if (folded or same) and max_relative_difference(_as_tensor(rewritten(probe)),
                                                            reference) <= FOLD_TOLERANCE:
                fused = rewritten
    if channels_last:
        fused = fused.to(memory_format=torch.channels_last)
    if jit:
        return TracedInference(fused, net, channels_last=channels_last)
    return fused


def _as_tensor(out) -> torch.Tensor:
    """The first tensor of a network output (a tensor, or a list of them finest first)."""
    return out[0] if isinstance(out, (list, tuple)) else out


class TracedInference(nn.Module):
    """An inference copy run through TorchScript: traced, frozen and ``optimize_for_inference``.

    A trace bakes the input shape into the graph (padding sizes, interpolation sizes), so one
    graph is built per (shape, dtype, device) on its first call, and kept only if its output
    differs from the eval-mode ``reference`` network on that very input by at most
    :data:`FOLD_TOLERANCE` of the largest output magnitude; otherwise, or when tracing fails,
    that shape keeps the eager copy. Multi-scale calls always use the eager copy.

    Args:
        eager: the eager inference copy (eval mode, batch norms folded).
        reference: the network it was made from, held weakly; without it (collected) a new
            shape keeps the eager copy.
        channels_last: give the graph its input in ``torch.channels_last`` memory format.
    """

    def __init__(self, eager: nn.Module, reference: nn.Module, *, channels_last: bool = True):
        super().__init__()
        self.eager = eager
        self.channels_last = channels_last
        self.__dict__["_reference"] = weakref.ref(reference)
        self.__dict__["_graphs"] = {}
        self.__dict__["_is_inference_copy"] = True
        self.eval()

    def graph_for(self, image: torch.Tensor):
        """The checked TorchScript graph for ``image``'s shape, dtype and device (None: eager)."""
        key = (tuple(image.shape), image.dtype, image.device)
        graphs = self.__dict__["_graphs"]
        if key not in graphs:
            graphs[key] = self._build(image)
        return graphs[key]

    def _build(self, image: torch.Tensor):
        reference = self.__dict__["_reference"]()
        if reference is None or reference.training:
            return None
        with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # tracer warnings about shape-dependent Python values
            x = image.clone()
            if self.channels_last:
                x = x.contiguous(memory_format=torch.channels_last)
            try:
                graph = torch.jit.trace(self.eager, x, check_trace=False)
                graph = torch.jit.optimize_for_inference(torch.jit.freeze(graph.eval()))
                graph(x)  # the profiling executor specialises on the first calls
                out = _as_tensor(graph(x))
            except Exception:  # noqa: BLE001 - any tracing failure falls back to the eager copy
                return None
            expected = _as_tensor(reference(image.clone()))
            if not isinstance(out, torch.Tensor) or out.shape != expected.shape:
                return None
            if max_relative_difference(out, expected) > FOLD_TOLERANCE:
                return None
        return graph

    def forward(self, image: torch.Tensor, *, multiscale: bool = False):
        """As the eager copy's forward: (B, 3, H, W) float RGB in [0, 1] → (B, 1, H, W)."""
        if multiscale or self.training:
            return self.eager(image, multiscale=multiscale) if multiscale else self.eager(image)
        graph = self.graph_for(image)
        if graph is None:
            return self.eager(image)
        if self.channels_last:
            image = image.contiguous(memory_format=torch.channels_last)
        return graph(image)

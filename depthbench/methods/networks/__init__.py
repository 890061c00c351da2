"""Depth networks: one interface, a registry, checkpoint loading.

Every network is a :class:`DepthNetwork`: ``net(image)`` maps (B, 3, H, W) float RGB in
[0, 1] (H and W multiples of 32; otherwise a :class:`~depthbench.core.errors.ShapeError`) to a
(B, 1, H, W) non-negative relative inverse depth at the input resolution. Each network
normalises its input internally (ImageNet mean/std, or monodepth2's 0.45/0.225 for
``resnet18_md2``). ``net.forward_multiscale(image)`` gives a list of predictions, finest first
(four sigmoid disparities for ``resnet18_md2``, one map for the others).

============== ===================================================== ============
name           network                                               parameters
============== ===================================================== ============
midas_small    MiDaS v2.1 small, official keys (EfficientNet-Lite3)  21,320,545
teacher_large  ResNet encoder + MiDaS decoder, the CPU-trainable      11,546,209
               stand-in for a large teacher
tiny           the same family, for tests                            222,369
resnet18_md2   ResNet-18 + monodepth2 decoder (baselines)            14,329,236
============== ===================================================== ============

All are randomly initialised by :func:`build_network`; :func:`load_pretrained` loads weights
(the official ``midas_v21_small_256.pt`` into ``midas_small``, or a checkpoint written by
:func:`save_network`). :class:`~depthbench.methods.networks.hf.HFDepthTeacher` wraps
transformers depth models (optional ``hf`` extra).
"""

from depthbench.methods.networks.base import DepthNetwork, check_image
from depthbench.methods.networks.checkpoint import load_pretrained, save_network
from depthbench.methods.networks.registry import NETWORKS, build_network

__all__ = ["NETWORKS", "build_network", "load_pretrained", "save_network", "DepthNetwork", "check_image",
           "HFDepthTeacher"]


def __getattr__(name: str):
    if name == "HFDepthTeacher":
        from depthbench.methods.networks.hf import HFDepthTeacher

        return HFDepthTeacher
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

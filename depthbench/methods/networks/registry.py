"""The depth networks, declared by name (imported lazily on use)."""

from __future__ import annotations

from typing import Any

from depthbench.core.errors import ConfigError
from depthbench.core.registry import Registry

__all__ = ["NETWORKS", "build_network"]

NETWORKS: Registry = Registry("network")

NETWORKS.declare("midas_small", "depthbench.methods.networks.midas:MidasSmall",
                 "MiDaS v2.1 small (EfficientNet-Lite3), loads the official midas_v21_small_256.pt")
NETWORKS.declare("teacher_large", "depthbench.methods.networks.fusion:TeacherLarge",
                 "11.5 M-parameter ResNet + MiDaS-decoder teacher, trainable on a CPU")
NETWORKS.declare("tiny", "depthbench.methods.networks.fusion:TinyDepthNet",
                 "0.22 M-parameter network for fast tests")
NETWORKS.declare("resnet18_md2", "depthbench.methods.networks.monodepth2:Resnet18Monodepth2",
                 "ResNet-18 + monodepth2 multi-scale disparity decoder")


def build_network(name: str, **kwargs: Any):
    """A new, randomly initialised network registered as ``name``.

    Args:
        name: a name in :data:`NETWORKS` (unknown names raise a RegistryError listing them).
        **kwargs: constructor arguments of that network (its ``config``).
    Returns:
        the :class:`~depthbench.methods.networks.base.DepthNetwork`, in training mode.
    """
    cls = NETWORKS.get(name)
    try:
        return cls(**kwargs)
    except TypeError as err:
        raise ConfigError(f"network {name!r}: invalid arguments {sorted(kwargs)}: {err}") from None

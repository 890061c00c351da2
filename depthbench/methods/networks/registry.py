"""The depth networks, declared by name (imported lazily on use).

``hf:<dir>`` names a Hugging Face ``transformers`` depth model (DPT, Depth Anything, ...) saved in
a local directory: :func:`build_network` loads it with its own weights
(:class:`~depthbench.methods.networks.hf.HFDepthTeacher`, optional ``hf`` extra).
"""

from __future__ import annotations

from typing import Any

from depthbench.core.errors import ConfigError
from depthbench.core.registry import Registry

__all__ = ["NETWORKS", "build_network", "HF_PREFIX", "ORACLE", "is_oracle"]

NETWORKS: Registry = Registry("network")

NETWORKS.declare("midas_small", "depthbench.methods.networks.midas:MidasSmall",
                 "MiDaS v2.1 small (EfficientNet-Lite3), loads the official midas_v21_small_256.pt")
NETWORKS.declare("midas_large", "depthbench.methods.networks.midas:MidasNet",
                 "MiDaS v2.1 large (ResNeXt-101 32x8d), loads the official midas_v21_384.pt")
NETWORKS.declare("leres", "depthbench.methods.networks.leres:LeReSDepth",
                 "LeReS depth network (ResNet-50 or ResNeXt-101), loads the official res50.pth / res101.pth")
NETWORKS.declare("teacher_large", "depthbench.methods.networks.fusion:TeacherLarge",
                 "11.5 M-parameter ResNet + MiDaS-decoder teacher, trainable on a CPU")
NETWORKS.declare("tiny", "depthbench.methods.networks.fusion:TinyDepthNet",
                 "0.22 M-parameter network for fast tests")
NETWORKS.declare("resnet18_md2", "depthbench.methods.networks.monodepth2:Resnet18Monodepth2",
                 "ResNet-18 + monodepth2 multi-scale disparity decoder")
NETWORKS.declare("oracle", "depthbench.methods.networks.oracle:OracleDepth",
                 "diagnostics only: the frame's true inverse depth, degraded (oracle:sigma=S,blur=B)")
NETWORKS.declare("hf", "depthbench.methods.networks.hf:HFDepthTeacher",
                 "a transformers depth model (DPT, Depth Anything) from a local directory: hf:<dir>")

#: Prefix of a Hugging Face model directory used as a network name.
HF_PREFIX = "hf:"
#: The oracle network's name; ``oracle:sigma=S,blur=B`` sets its degradation.
ORACLE = "oracle"


def is_oracle(name: str) -> bool:
    """True for ``oracle`` and ``oracle:<args>``: a network that reads ground-truth depth."""
    return name == ORACLE or name.startswith(ORACLE + ":")


def build_network(name: str, **kwargs: Any):
    """A new, randomly initialised network registered as ``name``.

    Args:
        name: a name in :data:`NETWORKS` (unknown names raise a RegistryError listing them), or
            ``hf:<dir>`` (a transformers model directory, loaded with its weights), or
            ``oracle:sigma=S,blur=B`` (the diagnostic oracle, see
            :mod:`depthbench.methods.networks.oracle`).
        **kwargs: constructor arguments of that network (its ``config``).
    Returns:
        the :class:`~depthbench.methods.networks.base.DepthNetwork`, in training mode (an
        ``hf:`` model in eval mode).
    """
    if name.startswith(HF_PREFIX):
        kwargs = {"path": name[len(HF_PREFIX):], **kwargs}
        name = "hf"
    elif name == "hf":
        raise ConfigError("network 'hf' needs the model's directory: write hf:<dir>")
    elif is_oracle(name):
        from depthbench.methods.networks.oracle import parse_oracle_spec

        kwargs = {**kwargs, **parse_oracle_spec(name)}
        name = ORACLE
    cls = NETWORKS.get(name)
    try:
        return cls(**kwargs)
    except ValueError as err:
        raise ConfigError(f"network {name!r}: {err}") from None
    except TypeError as err:
        raise ConfigError(f"network {name!r}: invalid arguments {sorted(kwargs)}: {err}") from None

"""What every method plug-in provides, and how ``depthbench run`` builds its config.

A method is a class registered in :data:`depthbench.methods.registry.METHODS` with

- ``name`` and ``config_class`` (a frozen dataclass; its fields are the single home of the
  defaults), presets in ``depthbench/methods/presets/<name>/<preset>.yaml``;
- ``ablations``: name -> list of ``key=value`` overrides (``full`` = none), optional;
- ``run(config, run_dir, *, resume, progress) -> dict``: train (if it trains), evaluate, and
  write the run directory (``depthbench.core.runs``).

The config is layered defaults < preset < ablation < ``--set`` overrides; the effective config
is saved in the run directory.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from depthbench.core.config import load_config
from depthbench.core.errors import ConfigError

__all__ = ["preset_dir", "build_config", "presets"]


def preset_dir(method: str) -> Path:
    """Folder of a method's YAML presets."""
    return Path(str(resources.files("depthbench.methods") / "presets" / method))


def presets(method: str) -> list[str]:
    """The preset names of a method."""
    d = preset_dir(method)
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def build_config(method_cls: Any, *, preset: str | None, ablation: str | None = None,
                 overrides: list[str] = ()) -> Any:
    """The effective config of a run: defaults < preset < ablation < overrides."""
    ablations: dict[str, list[str]] = getattr(method_cls, "ablations", {"full": []})
    layered = []
    if ablation is not None:
        if ablation not in ablations:
            raise ConfigError(f"unknown ablation {ablation!r} for {method_cls.name}; known: {', '.join(ablations)}")
        layered += list(ablations[ablation])
        if hasattr(method_cls.config_class, "__dataclass_fields__") and "ablation" in \
                method_cls.config_class.__dataclass_fields__:
            layered.append(f"ablation={ablation}")
    layered += list(overrides)
    return load_config(method_cls.config_class, preset=preset, preset_dir=preset_dir(method_cls.name),
                       overrides=layered)

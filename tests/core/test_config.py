from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import pytest
import yaml

from depthbench.core.config import from_dict, load_config, parse_overrides, save_config, to_dict
from depthbench.core.errors import ConfigError


@dataclass(frozen=True)
class Loss:
    w_photo: float = 1.0
    w_c: float = 0.01
    mode: Literal["l1", "sc"] = "l1"


@dataclass(frozen=True)
class Cfg:
    lr: float = 1e-4
    epochs: int = 15
    size: tuple[int, int] = (256, 384)
    name: str = "x"
    automask: bool = True
    teacher: str | None = None
    loss: Loss = field(default_factory=Loss)

    def __post_init__(self):
        if self.epochs < 1:
            raise ValueError(f"epochs must be >= 1, got {self.epochs}")


def test_layering_defaults_yaml_overrides(tmp_path):
    (tmp_path / "cpu.yaml").write_text("epochs: 2\nloss:\n  w_c: 0.5\n")
    cfg = load_config(Cfg, preset="cpu", preset_dir=tmp_path, overrides=["loss.mode=sc", "size=[64, 96]", "lr=3e-4"])
    assert cfg == Cfg(lr=3e-4, epochs=2, size=(64, 96), loss=Loss(w_c=0.5, mode="sc"))


def test_unknown_keys_rejected(tmp_path):
    with pytest.raises(ConfigError, match=r"Cfg.loss: unknown key\(s\) w_x; known: w_photo, w_c, mode"):
        load_config(Cfg, overrides=["loss.w_x=1"])
    with pytest.raises(ConfigError, match=r"unknown key\(s\) epoch"):
        from_dict(Cfg, {"epoch": 3})


def test_bad_values_rejected(tmp_path):
    with pytest.raises(ConfigError, match="Cfg.epochs: expected an integer, got 'many'"):
        load_config(Cfg, overrides=["epochs=many"])
    with pytest.raises(ConfigError, match="Cfg.loss.mode: 'l2' is not one of 'l1', 'sc'"):
        load_config(Cfg, overrides=["loss.mode=l2"])
    with pytest.raises(ConfigError, match="epochs must be >= 1, got 0"):
        load_config(Cfg, overrides=["epochs=0"])
    with pytest.raises(ConfigError, match="expected true or false"):
        load_config(Cfg, overrides=["automask=maybe"])
    with pytest.raises(ConfigError, match="unknown preset 'gpu'; known: cpu"):
        (tmp_path / "cpu.yaml").write_text("{}")
        load_config(Cfg, preset="gpu", preset_dir=tmp_path)
    with pytest.raises(ConfigError, match="expected key=value"):
        parse_overrides(["lr"])


@dataclass(frozen=True)
class Outer:
    loss: Loss = field(default_factory=lambda: Loss(w_photo=5.0, mode="sc"))


def test_partial_nested_mapping_keeps_the_fields_own_default():
    cfg = load_config(Outer, overrides=["loss.w_c=0.2"])
    assert cfg.loss == Loss(w_photo=5.0, w_c=0.2, mode="sc")


def test_optional_and_int_to_float():
    cfg = from_dict(Cfg, {"teacher": None, "lr": 1, "loss": {"w_photo": 2}})
    assert cfg.teacher is None and cfg.lr == 1.0 and isinstance(cfg.lr, float) and cfg.loss.w_photo == 2.0


def test_save_round_trip(tmp_path):
    cfg = load_config(Cfg, overrides=["teacher=ckpt.pt", "size=[1, 2]"])
    save_config(cfg, tmp_path / "config.yaml")
    data = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert data["size"] == [1, 2] and data["loss"]["mode"] == "l1"
    assert from_dict(Cfg, data) == cfg and to_dict(cfg) == data


def test_an_empty_mapping_override_clears_the_mapping():
    from depthbench.core.config import merge, parse_overrides

    base = {"student": {"network": "tiny", "args": {"output_activation": "softplus", "width": 8}}}
    cleared = merge(base, parse_overrides(["student.args={}", "student.network=oracle"]))
    assert cleared == {"student": {"network": "oracle", "args": {}}}
    merged = merge(base, parse_overrides(["student.args.width=16"]))
    assert merged["student"]["args"] == {"output_activation": "softplus", "width": 16}
    assert merge(base, {"student": {}}, clear_empty=False) == base

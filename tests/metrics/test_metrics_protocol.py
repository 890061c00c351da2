"""The protocol dataclass: frozen, versioned, validated, per-dataset defaults."""

from __future__ import annotations

import dataclasses

import pytest

from depthbench.core.errors import ConfigError
from depthbench.metrics import PROTOCOL_VERSION, EvalProtocol, protocol_for


def test_defaults_are_indoor_metric():
    p = EvalProtocol()
    assert (p.min_depth_m, p.max_depth_m, p.scaling, p.crop, p.version) == (0.1, 10.0, "none", None,
                                                                           PROTOCOL_VERSION)
    assert p.pred_range_m == (0.1, 10.0)


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        EvalProtocol().scaling = "median"


def test_per_dataset_defaults():
    for name in ("euroc", "openloris", "scannet", "synthetic", "somewhere-new"):
        p = protocol_for(name)
        assert (p.min_depth_m, p.max_depth_m) == (0.1, 10.0)
    void = protocol_for("void")
    assert (void.min_depth_m, void.max_depth_m, void.pred_range_m) == (0.2, 5.0, (0.1, 8.0))
    assert protocol_for("euroc", scaling="median", max_depth_m=8).max_depth_m == 8.0


def test_round_trip_and_unknown_keys():
    p = EvalProtocol(scaling="lsq-inv", crop=(0.1, 0.9, 0.0, 1.0), name="x")
    assert EvalProtocol.from_dict(p.to_dict()) == p
    with pytest.raises(ConfigError, match="unknown key"):
        EvalProtocol.from_dict({**p.to_dict(), "median": True})
    with pytest.raises(ConfigError, match="unknown key"):
        protocol_for("euroc", max_depth=5)


@pytest.mark.parametrize("kwargs, message", [
    ({"scaling": "mean"}, "scaling"),
    ({"min_depth_m": 5.0, "max_depth_m": 1.0}, "min_depth_m < max_depth_m"),
    ({"crop": (0.5, 0.4, 0.0, 1.0)}, "crop"),
    ({"crop": (0.0, 1.0)}, "4 fractions"),
    ({"resize": "cubic"}, "resize"),
    ({"version": PROTOCOL_VERSION + 1}, "version"),
    ({"min_depth_m": 0.0}, "pred_min_m"),
    ({"max_depth_m": float("inf")}, "finite"),
])
def test_invalid_values_rejected(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        EvalProtocol(**kwargs)


def test_crop_box_truncates_like_monodepth2():
    p = EvalProtocol(crop=(0.40810811, 0.99189189, 0.03594771, 0.96405229))
    assert p.crop_box(375, 1242) == (153, 371, 44, 1197)

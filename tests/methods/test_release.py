"""The committed release networks still score their recorded zero-shot numbers on held-out worlds."""

from __future__ import annotations

import json

import pytest
import torch

from depthbench.methods.networks import load_pretrained
from depthbench.methods.pretrain_teacher import HELDOUT_FIRST_SEED, check_quality
from depthbench.methods.selfsup import RELEASE_DIR

RELEASES = sorted(RELEASE_DIR.glob("*.json"))


@pytest.mark.parametrize("record_path", RELEASES, ids=[p.stem for p in RELEASES])
def test_release_network_matches_its_record(record_path, tmp_path):
    record = json.loads(record_path.read_text())
    ckpt = record_path.with_suffix(".pt")
    assert ckpt.stat().st_size < 25_000_000
    assert record["heldout_first_seed"] == HELDOUT_FIRST_SEED > record["train_first_seed"] + record["train_worlds"]
    net = load_pretrained(record["network"], ckpt)
    assert sum(p.numel() for p in net.parameters()) == record["parameters"]
    quality = check_quality(net, record, cache_dir=tmp_path)  # rendered afresh: the worlds as they are now
    for key, value in record["check"]["zero_shot"].items():
        assert quality[key] == pytest.approx(value, abs=2e-3), key
    # with a least-squares scale and shift, the network is far better than a constant depth
    constant = check_quality(_Constant(), record, cache_dir=tmp_path)
    assert quality["lsq-inv/abs_rel"] < 0.8 * constant["lsq-inv/abs_rel"]
    assert quality["lsq-inv/a1"] > constant["lsq-inv/a1"] + 0.1


class _Constant(torch.nn.Module):
    """A 'network' predicting the same value everywhere: the baseline any depth network must beat."""

    def forward(self, image):
        return torch.ones_like(image[:, :1])


def test_every_release_network_is_there():
    assert {p.stem for p in RELEASES} == {"teacher", "student", "teacher-depth"}

"""Fixtures for method tests: a tiny synthetic EuRoC-like data root and a tiny network checkpoint."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def synthetic_root(tmp_path_factory):
    """``prepare synthetic --preset tiny`` of the EuRoC-like paper split at 64 x 96."""
    from depthbench.cli.main import main

    root = tmp_path_factory.mktemp("data")
    code = main(["prepare", "synthetic", "--out", str(root), "--preset", "tiny", "--size", "64x96",
                 "--sequences", "V1_01_easy", "V1_02_medium", "V2_01_easy", "--no-progress"])
    assert code == 0
    return root


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    """A randomly initialised ``tiny`` network saved in the depthbench checkpoint format."""
    import torch

    from depthbench.methods.networks import build_network, save_network

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("ckpt") / "tiny.pt"
    save_network(build_network("tiny"), path)
    return path

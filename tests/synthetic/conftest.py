"""Shared fixtures of the synthetic-world tests (tiny sequences, built once per session)."""

from __future__ import annotations

import pytest

from depthbench.synthetic import SyntheticSequence, SynthSequenceSpec
from depthbench.synthetic.params import MotionParams


@pytest.fixture(scope="session")
def mav_seq() -> SyntheticSequence:
    """A 3 s EuRoC-like MAV sequence in Vicon room 1 at 20 Hz."""
    spec = SynthSequenceSpec(
        name="V1_01_easy",
        family="euroc-vicon",
        seed=1,
        rig="mav",
        camera_rate_hz=20.0,
        duration_s=3.0,
        trajectory_seed=1,
        motion=MotionParams(speed_m_s=0.8),
    )
    return SyntheticSequence(spec)


@pytest.fixture(scope="session")
def wheeled_seq() -> SyntheticSequence:
    spec = SynthSequenceSpec(
        name="office1-1",
        family="openloris-office",
        seed=15,
        rig="wheeled",
        camera_rate_hz=30.0,
        duration_s=4.0,
        trajectory_seed=1,
        t0_ns=1560000000_000000000,
    )
    return SyntheticSequence(spec)


@pytest.fixture(scope="session")
def handheld_seq() -> SyntheticSequence:
    spec = SynthSequenceSpec(
        name="advio-01",
        family="advio-mall",
        seed=31,
        rig="handheld",
        camera_rate_hz=60.0,
        duration_s=2.0,
        trajectory_seed=1,
        t0_ns=2_000_000_000,
    )
    return SyntheticSequence(spec)

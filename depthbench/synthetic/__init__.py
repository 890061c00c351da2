"""The synthetic world: scenes, renderer, trajectories, IMU and simulated VIO (docs/synthetic.md)."""

from depthbench.synthetic.sequence import (
    ImuData,
    Render,
    SyntheticSequence,
    SynthSequenceSpec,
    pretraining_specs,
    sequence_specs,
)

__all__ = ["ImuData", "Render", "SynthSequenceSpec", "SyntheticSequence", "pretraining_specs", "sequence_specs"]

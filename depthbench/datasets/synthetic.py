"""``prepare synthetic``: depthbench's synthetic world rendered straight into the format.

No native files in between: each frame is rendered at the stored size with a pinhole camera
(the dataset rig's intrinsics scaled to that size), with true z-depth, ``gt`` poses, the
simulated VIO as pose source ``vio-sim`` and its SLAM points as sparse source ``vio-sim``,
wheel odometry as ``odom`` for the wheeled rig, and the IMU. Sequences are those of
:func:`depthbench.synthetic.sequence.sequence_specs` for each dataset the world stands in for.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from depthbench.core.errors import ConfigError
from depthbench.datasets.adapter import Adapter, NativeSequence, PoseSource, PrepareOptions, SourceSequence
from depthbench.datasets.format import ImuData
from depthbench.geometry.cameras import PinholeCamera

__all__ = ["SyntheticAdapter", "DEFAULT_SIZE"]

#: Stored size of synthetic sequences unless ``--size`` says otherwise (the paper's EuRoC size).
DEFAULT_SIZE = (256, 384)
DATASETS = ("euroc", "openloris", "scannet", "advio")

HELP = """\
The synthetic world needs no download: 'depthbench prepare synthetic --out data --preset demo'
renders EuRoC-, OpenLORIS-, ScanNet- and ADVIO-like sequences straight into data/synthetic/."""


class _RenderFrame:
    """Picklable frame loader: renders frame ``ref`` of one synthetic sequence at the stored size."""

    def __init__(self, spec, dataset: str, K: np.ndarray, width: int, height: int):
        self.spec, self.dataset, self.K, self.width, self.height = spec, dataset, K, width, height
        self._seq = None

    def __getstate__(self):
        return {**self.__dict__, "_seq": None}

    @property
    def sequence(self):
        if self._seq is None:
            from depthbench.synthetic.sequence import SyntheticSequence

            self._seq = SyntheticSequence(self.spec)
        return self._seq

    def __call__(self, ref: int):
        from depthbench.synthetic.rigs import rig_for

        r = self.sequence.render(int(ref), self.K, self.width, self.height, rig_for(self.dataset).T_body_cam)
        return r.image, r.depth_m


class _SparsePoints:
    """The ``vio-sim`` sparse points of a stored frame (corners of the stored image)."""

    def __init__(self, loader: _RenderFrame):
        self.loader = loader

    def __call__(self, ref: int, image: np.ndarray, depth_m: np.ndarray):
        from depthbench.synthetic.sequence import Render

        render = Render(image, depth_m, np.eye(4), np.zeros(depth_m.shape, bool))
        uv, d = self.loader.sequence.sparse_points(int(ref), render, self.loader.K)
        return {"vio-sim": (uv, d)}


class SyntheticAdapter(Adapter):
    """The synthetic world, rendered straight into the format."""

    name = "synthetic"
    default_size = DEFAULT_SIZE
    help_text = HELP
    needs_src = False

    def __init__(self):
        self.preset = "demo"
        self.seed = 0
        self.frames: int | None = None

    def configure(self, *, preset: str | None = None, seed: int | None = None, frames: int | None = None) -> None:
        """``--preset`` (tiny | demo | full), ``--seed`` (added to every world seed) and
        ``--frames`` (frames per sequence, replacing the preset's length)."""
        if preset is not None:
            self.preset = preset
        if seed is not None:
            self.seed = seed
        if frames is not None:
            if frames < 2:
                raise ConfigError(f"--frames must be >= 2, got {frames}")
            self.frames = frames

    def _specs(self):
        from dataclasses import replace

        from depthbench.synthetic.sequence import sequence_specs

        for dataset in DATASETS:
            for spec in sequence_specs(dataset, self.preset):
                if self.frames is not None:
                    spec = replace(spec, duration_s=(self.frames - 1) / spec.camera_rate_hz)
                yield dataset, (replace(spec, seed=spec.seed + self.seed) if self.seed else spec)

    def discover(self, src: Path | None) -> list[SourceSequence]:
        return [SourceSequence(spec.name, Path(f"synthetic:{dataset}/{spec.name}"), "render",
                               {"dataset": dataset, "spec": spec}) for dataset, spec in self._specs()]

    def open(self, source: SourceSequence, options: PrepareOptions) -> NativeSequence:
        from depthbench.synthetic.rigs import rig_for

        dataset, spec = source.info["dataset"], source.info["spec"]
        rig = rig_for(dataset)
        height, width = options.size or DEFAULT_SIZE
        K = rig.K_at(width, height)
        loader = _RenderFrame(spec, dataset, K, width, height)
        seq = loader.sequence
        T_bc = rig.T_body_cam
        n = seq.num_frames
        ones = np.ones(n, dtype=bool)
        poses = {
            "gt": PoseSource(seq.T_world_body @ T_bc, ones, True, "synthetic ground truth"),
            "vio-sim": PoseSource(seq.T_world_body_vio @ T_bc, ones.copy(), True,
                                  f"simulated VIO (drift, scale error {seq.vio_scale - 1:+.2%}); "
                                  "parameters in docs/synthetic.md"),
        }
        if seq.wheel_odometry is not None:
            poses["odom"] = PoseSource(seq.wheel_odometry @ T_bc, ones.copy(), True,
                                       "simulated wheel odometry (planar dead reckoning)")
        camera = PinholeCamera(width, height, K[0, 0], K[1, 1], K[0, 2], K[1, 2])
        return NativeSequence(
            name=spec.name, t_ns=seq.t_ns.copy(), refs=list(range(n)), load_frame=loader, camera=camera,
            T_body_cam=T_bc, channels=3, poses=poses,
            imu=ImuData(seq.imu.t_ns, seq.imu.gyro, seq.imu.accel), sparse=_SparsePoints(loader),
            sparse_info={"vio-sim": (False, "simulated SLAM points: corners with noisy VIO-scale depth and "
                                            "outliers (docs/synthetic.md)")},
            raw_model="pinhole", raw_params={"like": dataset, "family": spec.family, "world_seed": spec.seed,
                                             "trajectory_seed": spec.trajectory_seed, "preset": self.preset},
            attrs={"synthetic_like": dataset, "synthetic_family": spec.family},
            source=f"depthbench prepare synthetic --preset {self.preset} (seed offset {self.seed})",
        )

"""One synthetic sequence: a world, a continuous-time trajectory, IMU, simulated VIO and a renderer.

:class:`SynthSequenceSpec` names the sequence and fixes every random choice (``seed`` picks the
world, ``trajectory_seed`` the path through it); :func:`sequence_specs` lists the sequences that
mirror each real dataset's splits; :class:`SyntheticSequence` is what the native-format writers
and the tests read from.

Time: ``t_ns`` are int64 nanoseconds on the dataset's clock; internally the trajectory runs on
``tau`` = seconds since the first IMU sample. World frame: z up, gravity (0, 0, -g), metres.
``T_a_b`` maps points from frame b to frame a.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from depthbench.core.errors import ConfigError, ShapeError
from depthbench.synthetic.params import (
    FAMILY_NAMES,
    RIG_NAMES,
    ImageParams,
    ImuParams,
    MotionParams,
    MovingObjectParams,
    OdometryParams,
    SparseParams,
    VioParams,
)

__all__ = [
    "SynthSequenceSpec",
    "SyntheticSequence",
    "Render",
    "ImuData",
    "sequence_specs",
    "pretraining_specs",
    "DATASETS",
    "PRESETS",
]

PRESETS = ("tiny", "demo", "full")
DATASETS = ("euroc", "openloris", "scannet", "advio")
TINY_FRAMES = 8


@dataclass(frozen=True)
class SynthSequenceSpec:
    """Everything that determines one synthetic sequence (same spec -> same bytes).

    Attributes:
        name: the real dataset's sequence name, e.g. "V1_01_easy", "office1-2", "scene0000_00".
        family: scene family (see :data:`depthbench.synthetic.params.FAMILY_NAMES`).
        seed: picks the world (room shape, textures, clutter, lights).
        rig: "mav" | "wheeled" | "handheld".
        camera_rate_hz: camera frame rate.
        duration_s: span of the camera frames, seconds (frames = floor(duration * rate) + 1).
        trajectory_seed: picks the path through the world (sequences of one room differ here).
        t0_ns: timestamp of the first camera frame, int nanoseconds.
        image, imu, vio, sparse, odometry, motion, moving: nested parameters (defaults documented
            in their classes).
    """

    name: str
    family: str
    seed: int
    rig: str
    camera_rate_hz: float
    duration_s: float
    trajectory_seed: int = 0
    t0_ns: int = 1403636579763555584
    image: ImageParams = field(default_factory=ImageParams)
    imu: ImuParams = field(default_factory=ImuParams)
    vio: VioParams = field(default_factory=VioParams)
    sparse: SparseParams = field(default_factory=SparseParams)
    odometry: OdometryParams = field(default_factory=OdometryParams)
    motion: MotionParams = field(default_factory=MotionParams)
    moving: MovingObjectParams = field(default_factory=MovingObjectParams)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"SynthSequenceSpec.name: expected a non-empty string, got {self.name!r}")
        if self.family not in FAMILY_NAMES:
            raise ConfigError(f"SynthSequenceSpec.family: unknown family {self.family!r}; expected one of "
                              f"{', '.join(FAMILY_NAMES)}")
        if self.rig not in RIG_NAMES:
            raise ConfigError(f"SynthSequenceSpec.rig: unknown rig {self.rig!r}; expected one of "
                              f"{', '.join(RIG_NAMES)}")
        for name in ("seed", "trajectory_seed", "t0_ns"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 0:
                raise ConfigError(f"SynthSequenceSpec.{name}: expected an int >= 0, got {v!r}")
        if not (self.camera_rate_hz > 0 and np.isfinite(self.camera_rate_hz)):
            raise ConfigError(f"SynthSequenceSpec.camera_rate_hz: expected > 0, got {self.camera_rate_hz!r}")
        if not (self.duration_s >= 0 and np.isfinite(self.duration_s)):
            raise ConfigError(f"SynthSequenceSpec.duration_s: expected >= 0, got {self.duration_s!r}")
        if self.t0_ns < int(round(self.imu.lead_s * 1e9)):
            raise ConfigError("SynthSequenceSpec.t0_ns: must be at least imu.lead_s after the clock's zero")

    @property
    def num_frames(self) -> int:
        """Number of camera frames."""
        return int(np.floor(self.duration_s * self.camera_rate_hz + 1e-9)) + 1


@dataclass(frozen=True)
class Render:
    """One rendered view.

    Attributes:
        image: (H, W, 3) uint8 RGB after exposure, optics and sensor noise.
        depth_m: (H, W) float32 z-depth in metres along the camera's optical axis; 0 = no surface.
        T_world_cam: (4, 4) float64 camera -> world.
        moving_mask: (H, W) bool, True where a moving object is the visible surface.
        gain: the exposure gain applied to this frame (linear).
    """

    image: np.ndarray
    depth_m: np.ndarray
    T_world_cam: np.ndarray
    moving_mask: np.ndarray
    gain: float = 1.0


@dataclass(frozen=True)
class ImuData:
    """IMU samples in the body frame.

    Attributes:
        t_ns: (K,) int64 timestamps.
        gyro: (K, 3) float64 rad / s (measured = true + bias + noise), or None if not requested.
        accel: (K, 3) float64 m / s^2 specific force including gravity (at rest: +g along the
            body's up axis), or None if not requested.
        bias_gyro: (K, 3) float64 true gyro bias, rad / s (None with ``gyro``).
        bias_accel: (K, 3) float64 true accelerometer bias, m / s^2 (None with ``accel``).
        params: the noise parameters used (rate_hz is the actual sample rate).
    """

    t_ns: np.ndarray
    gyro: np.ndarray | None
    accel: np.ndarray | None
    bias_gyro: np.ndarray | None
    bias_accel: np.ndarray | None
    params: ImuParams


# ----------------------------------------------------------------------------------------------
# Presets and the datasets' sequence names


def _frames_duration(frames: int, rate: float) -> float:
    return (frames - 1) / rate


_EUROC = {
    # name: (family, world seed, trajectory seed, difficulty, full duration s)
    "MH_01_easy": ("euroc-hall", 3, 1, 0, 182.0),
    "MH_02_easy": ("euroc-hall", 3, 2, 0, 150.0),
    "MH_03_medium": ("euroc-hall", 3, 3, 1, 132.0),
    "MH_04_difficult": ("euroc-hall", 3, 4, 2, 99.0),
    "MH_05_difficult": ("euroc-hall", 3, 5, 2, 111.0),
    "V1_01_easy": ("euroc-vicon", 1, 1, 0, 144.0),
    "V1_02_medium": ("euroc-vicon", 1, 2, 1, 84.0),
    "V1_03_difficult": ("euroc-vicon", 1, 3, 2, 105.0),
    "V2_01_easy": ("euroc-vicon", 2, 1, 0, 112.0),
    "V2_02_medium": ("euroc-vicon", 2, 2, 1, 115.0),
    "V2_03_difficult": ("euroc-vicon", 2, 3, 2, 115.0),
}
_EUROC_DEMO = ("V1_01_easy", "V1_02_medium", "V2_01_easy")

_OPENLORIS_SCENES = {
    # scene: (family, world seed, full durations per sequence)
    "cafe1": ("openloris-cafe", 11, (220.0, 180.0)),
    "market1": ("openloris-market", 12, (250.0, 200.0, 230.0)),
    "corridor1": ("openloris-corridor", 13, (150.0, 120.0, 140.0, 160.0, 130.0)),
    "home1": ("openloris-home", 14, (120.0, 100.0, 110.0, 90.0, 100.0)),
    "office1": ("openloris-office", 15, (50.0, 45.0, 40.0, 55.0, 45.0, 60.0, 50.0)),
}
_OPENLORIS_DEMO = ("office1-1", "office1-2")

_ADVIO_VENUES = ((range(1, 8), 31), (range(8, 13), 32), (range(13, 18), 33), (range(18, 20), 34),
                 (range(20, 24), 35))
_ADVIO_DEMO = ("advio-01",)

_SCANNET_DEMO = ("scene0000_00", "scene0001_00")

# How the MAV flies. V1_01_easy, V1_02_medium and V2_01_easy are tuned so that the medians of
# speed and angular rate over 0.1 s windows of the ground truth match those of the real
# sequences' state_groundtruth_estimate0 (V1_01 0.40 m/s, 11.7 deg/s; V1_02 0.93 m/s, 29.3 deg/s;
# V2_01 0.31 m/s, 10.7 deg/s) within 25 %, in every preset (docs/synthetic.md, "EuRoC-like
# flights"). The yaw follows the path direction through a low-pass of seconds (a multirotor need
# not point where it flies) plus a slow look-around. The other sequences use their difficulty's
# settings.
_EUROC_MOTION_EASY = MotionParams(speed_m_s=0.4, yaw_amplitude_deg=12.0, yaw_period_s=10.0, yaw_lowpass_s=3.0,
                                  attitude_wobble_deg=0.6, height_m=(1.0, 1.8), still_s=1.0)
_EUROC_MOTION_MEDIUM = MotionParams(speed_m_s=1.05, speed_variation=0.35, yaw_amplitude_deg=30.0, yaw_period_s=8.0,
                                    yaw_lowpass_s=3.0, attitude_wobble_deg=0.3, accel_m_s2=2.0,
                                    lateral_accel_m_s2=2.5, turn_rate_deg_s=120.0, still_s=1.0)
_EUROC_MOTION_DIFFICULT = MotionParams(speed_m_s=1.2, speed_variation=0.35, yaw_amplitude_deg=50.0, yaw_period_s=6.0,
                                       yaw_lowpass_s=1.5, attitude_wobble_deg=0.8, accel_m_s2=2.5,
                                       lateral_accel_m_s2=3.0, turn_rate_deg_s=150.0, still_s=1.0)
_DIFFICULTY_MOTION = {0: _EUROC_MOTION_EASY, 1: _EUROC_MOTION_MEDIUM, 2: _EUROC_MOTION_DIFFICULT}
_EUROC_SEQUENCE_MOTION = {
    "V1_01_easy": _EUROC_MOTION_EASY,
    "V1_02_medium": _EUROC_MOTION_MEDIUM,
    "V2_01_easy": replace(_EUROC_MOTION_EASY, speed_m_s=0.3, yaw_amplitude_deg=8.0, yaw_lowpass_s=2.5,
                          attitude_wobble_deg=0.5),
}
# IMU data starts this long before the first camera frame: the MAV rests for ``still_s`` and has
# reached its cruise speed by the first frame.
_EUROC_IMU_LEAD_S = 3.0


def _duration(preset: str, full_s: float, rate: float, demo_frames: int) -> float:
    if preset == "tiny":
        return _frames_duration(TINY_FRAMES, rate)
    if preset == "demo":
        return _frames_duration(demo_frames, rate)
    return full_s


def _euroc_specs(preset: str) -> list[SynthSequenceSpec]:
    names = list(_EUROC) if preset == "full" else list(_EUROC_DEMO)
    out = []
    for name in names:
        family, seed, tseed, difficulty, full_s = _EUROC[name]
        image = ImageParams(exposure_log_std=(0.10, 0.15, 0.25)[difficulty])
        out.append(SynthSequenceSpec(
            name=name, family=family, seed=seed, rig="mav", camera_rate_hz=20.0,
            duration_s=_duration(preset, full_s, 20.0, 300), trajectory_seed=tseed,
            t0_ns=1403636579763555584 + list(_EUROC).index(name) * 86_400 * 10**9,
            image=image, imu=ImuParams(lead_s=_EUROC_IMU_LEAD_S),
            motion=_EUROC_SEQUENCE_MOTION.get(name, _DIFFICULTY_MOTION[difficulty])))
    return out


def _openloris_specs(preset: str) -> list[SynthSequenceSpec]:
    out = []
    names = []
    for scene, (family, seed, durations) in _OPENLORIS_SCENES.items():
        for j, full_s in enumerate(durations):
            names.append((f"{scene}-{j + 1}", family, seed, j + 1, full_s))
    if preset != "full":
        names = [n for n in names if n[0] in _OPENLORIS_DEMO]
    for name, family, seed, tseed, full_s in names:
        out.append(SynthSequenceSpec(
            name=name, family=family, seed=seed, rig="wheeled", camera_rate_hz=30.0,
            duration_s=_duration(preset, full_s, 30.0, 300), trajectory_seed=tseed,
            t0_ns=1560000000_000000000 + (seed * 10 + tseed) * 3600 * 10**9))
    return out


def _scannet_specs(preset: str) -> list[SynthSequenceSpec]:
    if preset == "full":
        names = [f"scene{i:04d}_{j:02d}" for i in range(10) for j in range(2)]
    else:
        names = list(_SCANNET_DEMO)
    out = []
    for name in names:
        scene, scan = int(name[5:9]), int(name[10:12])
        full_s = 60.0 + 10.0 * ((scene * 7 + scan * 3) % 7)
        out.append(SynthSequenceSpec(
            name=name, family="scannet-room", seed=100 + scene, rig="handheld", camera_rate_hz=30.0,
            duration_s=_duration(preset, full_s, 30.0, 300), trajectory_seed=scan + 1,
            t0_ns=2_000_000_000,
            image=ImageParams(exposure_log_std=0.15),
            motion=MotionParams(speed_m_s=0.35, yaw_amplitude_deg=70.0, yaw_period_s=10.0, pitch_deg=-15.0)))
    return out


def _advio_specs(preset: str) -> list[SynthSequenceSpec]:
    numbers = range(1, 24) if preset == "full" else [int(n[-2:]) for n in _ADVIO_DEMO]
    imu = ImuParams(rate_hz=100.0, gyro_noise_density=2.4e-3, gyro_random_walk=5.1e-5,
                    accel_noise_density=4.8e-3, accel_random_walk=2.1e-4)
    out = []
    for n in numbers:
        seed = next(s for r, s in _ADVIO_VENUES if n in r)
        full_s = 100.0 + 10.0 * ((n * 5) % 15)
        out.append(SynthSequenceSpec(
            name=f"advio-{n:02d}", family="advio-mall", seed=seed, rig="handheld", camera_rate_hz=60.0,
            duration_s=_duration(preset, full_s, 60.0, 300), trajectory_seed=n, t0_ns=2_000_000_000,
            imu=imu, motion=MotionParams(speed_m_s=1.1, yaw_amplitude_deg=20.0, yaw_period_s=9.0,
                                          pitch_deg=-8.0)))
    return out


_DATASET_SPECS = {
    "euroc": _euroc_specs,
    "openloris": _openloris_specs,
    "scannet": _scannet_specs,
    "advio": _advio_specs,
}


def sequence_specs(dataset: str, preset: str) -> list[SynthSequenceSpec]:
    """The synthetic sequences standing in for ``dataset``'s real ones.

    Args:
        dataset: "euroc", "openloris", "scannet" or "advio".
        preset: "tiny" (8 frames per sequence, the demo's sequences; for tests), "demo" (300 frames
            per sequence: EuRoC V1_01_easy, V1_02_medium, V2_01_easy; OpenLORIS office1-1,
            office1-2; ScanNet scene0000_00, scene0001_00; ADVIO advio-01) or "full" (every real
            sequence name, real-like durations).
    Returns:
        specs in the dataset's order. Sequences of one real room share ``seed`` (one world) and
        differ in ``trajectory_seed``.
    """
    if dataset not in _DATASET_SPECS:
        raise ConfigError(f"unknown dataset {dataset!r}; expected one of {', '.join(_DATASET_SPECS)}")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")
    return _DATASET_SPECS[dataset](preset)


_FAMILY_RIG = {
    "euroc-vicon": ("mav", 20.0),
    "euroc-hall": ("mav", 20.0),
    "openloris-home": ("wheeled", 30.0),
    "openloris-corridor": ("wheeled", 30.0),
    "openloris-office": ("wheeled", 30.0),
    "openloris-market": ("wheeled", 30.0),
    "openloris-cafe": ("wheeled", 30.0),
    "scannet-room": ("handheld", 30.0),
    "advio-mall": ("handheld", 30.0),
}

PRETRAIN_FIRST_SEED = 10_000


def pretraining_specs(n: int, *, first_seed: int = PRETRAIN_FIRST_SEED, families=None,
                      frames: int = 60, camera_rate_hz: float = 10.0) -> list[SynthSequenceSpec]:
    """``n`` sequences in ``n`` distinct worlds, cycling through ``families`` (default: all).

    Named dataset sequences use world seeds below 1000; pretraining worlds start at ``first_seed``
    so a teacher pretrained here never saw an evaluation world.
    """
    fams = tuple(FAMILY_NAMES if families is None else families)
    for f in fams:
        if f not in _FAMILY_RIG:
            raise ConfigError(f"unknown family {f!r}; expected one of {', '.join(_FAMILY_RIG)}")
    out = []
    for k in range(int(n)):
        family = fams[k % len(fams)]
        rig, _ = _FAMILY_RIG[family]
        out.append(SynthSequenceSpec(
            name=f"pretrain-{first_seed + k:06d}", family=family, seed=first_seed + k, rig=rig,
            camera_rate_hz=camera_rate_hz, duration_s=_frames_duration(frames, camera_rate_hz),
            trajectory_seed=k, t0_ns=2_000_000_000,
            moving=MovingObjectParams(count=0)))
    return out


# ----------------------------------------------------------------------------------------------


class SyntheticSequence:
    """A synthetic sequence, everything computed from its spec (deterministic).

    Attributes:
        spec: the :class:`SynthSequenceSpec`.
        world: the :class:`depthbench.synthetic.scene.World` (shared between sequences of a room).
        trajectory: the continuous-time :class:`depthbench.synthetic.trajectory.Trajectory`.
        t_ns: (N,) int64 camera timestamps, strictly increasing, ``t_ns[0] == spec.t0_ns``.
        T_world_body: (N, 4, 4) float64 ground-truth body poses at ``t_ns``.
        imu: :class:`ImuData` at ``spec.imu.rate_hz`` covering the camera span plus lead and tail.
        T_world_body_vio: (N, 4, 4) float64 simulated VIO poses (same world frame, drifting).
        vio_scale: the VIO's metric scale factor (1 + scale error).
        wheel_odometry: (N, 4, 4) float64 planar odometry poses for the wheeled rig, else None.
    """

    def __init__(self, spec: SynthSequenceSpec):
        from depthbench.synthetic import families, imu, trajectory, vio

        if not isinstance(spec, SynthSequenceSpec):
            raise ConfigError(f"SyntheticSequence: expected a SynthSequenceSpec, got {type(spec).__name__}")
        self.spec = spec
        self.world = families.build_world(spec.family, spec.seed)
        n = spec.num_frames
        k = np.arange(n, dtype=np.int64)
        self.t_ns = spec.t0_ns + np.round(k * (1e9 / spec.camera_rate_hz)).astype(np.int64)
        self._t_ref_ns = int(spec.t0_ns - int(round(spec.imu.lead_s * 1e9)))
        t_end_s = (int(self.t_ns[-1]) - self._t_ref_ns) * 1e-9 + spec.imu.tail_s
        self.trajectory = trajectory.make_trajectory(self.world, spec, t_end_s)
        self.T_world_body = self.T_world_body_at(self.t_ns)
        self.imu = imu.simulate_imu(self.trajectory, self._imu_times(spec.imu.rate_hz), self._t_ref_ns,
                                    spec.imu, seed=(spec.seed, spec.trajectory_seed))
        self.T_world_body_vio, self.vio_scale = vio.simulate_vio_poses(
            self.T_world_body, self.t_ns, spec.vio, seed=(spec.seed, spec.trajectory_seed))
        self._odom = None
        self.wheel_odometry = None
        if spec.rig == "wheeled":
            self._odom = vio.WheelOdometry(self.trajectory, self._imu_times(200.0), self._t_ref_ns,
                                           spec.odometry, seed=(spec.seed, spec.trajectory_seed))
            self.wheel_odometry = self._odom.at(self.t_ns)[0]
        self._moving = self.world.place_moving_objects(self.trajectory, spec, t_end_s)

    # -- time ---------------------------------------------------------------------------------
    def _tau(self, t_ns) -> np.ndarray:
        t_ns = np.asarray(t_ns, dtype=np.int64)
        return (t_ns - self._t_ref_ns).astype(np.float64) * 1e-9

    def _imu_times(self, rate_hz: float) -> np.ndarray:
        span_ns = int(self.t_ns[-1]) + int(round(self.spec.imu.tail_s * 1e9)) - self._t_ref_ns
        count = int(np.floor(span_ns * 1e-9 * rate_hz + 1e-9)) + 1
        return self._t_ref_ns + np.round(np.arange(count) * (1e9 / rate_hz)).astype(np.int64)

    @property
    def num_frames(self) -> int:
        return int(self.t_ns.shape[0])

    @property
    def moving_objects(self) -> list:
        """The sequence's :class:`~depthbench.synthetic.scene.MovingObject` list (may be empty)."""
        return list(self._moving)

    @property
    def time_range_ns(self) -> tuple[int, int]:
        """(first, last) timestamps at which the continuous trajectory is defined."""
        return self._t_ref_ns, int(self.t_ns[-1]) + int(round(self.spec.imu.tail_s * 1e9))

    # -- ground truth -------------------------------------------------------------------------
    def T_world_body_at(self, t_ns) -> np.ndarray:
        """(M, 4, 4) float64 ground-truth body poses at int64 ``t_ns`` (M,) (any time in range)."""
        t = np.atleast_1d(np.asarray(t_ns))
        if t.ndim != 1:
            raise ShapeError(f"t_ns: expected shape (M,), got {t.shape}")
        return self.trajectory.T_world_body(self._tau(t))

    def velocity_world_at(self, t_ns) -> np.ndarray:
        """(M, 3) float64 body velocity in the world frame, m / s."""
        t = np.atleast_1d(np.asarray(t_ns))
        return self.trajectory.velocity_world(self._tau(t))

    def imu_at_rate(self, rate_hz: float, *, gyro: bool = True, accel: bool = True,
                    noise: bool = True) -> ImuData:
        """IMU samples at another rate (same clock, same bias processes, fresh white noise).

        Args:
            rate_hz: sample rate, e.g. 250 (D435i accel) or 400 (D435i gyro).
            gyro, accel: which channels to produce (the other is None).
            noise: False gives the exact, bias-free values (for tests and debugging).
        """
        from depthbench.synthetic import imu

        if not (rate_hz > 0):
            raise ConfigError(f"imu_at_rate: rate_hz must be > 0, got {rate_hz!r}")
        return imu.simulate_imu(self.trajectory, self._imu_times(rate_hz), self._t_ref_ns, self.spec.imu,
                                seed=(self.spec.seed, self.spec.trajectory_seed), gyro=gyro, accel=accel,
                                noise=noise, bias_source=self.imu)

    def wheel_odometry_at(self, t_ns):
        """Wheel odometry at ``t_ns`` (M,): (T_odom_base (M, 4, 4), v_base (M, 3) m/s, w_base (M, 3) rad/s).

        The odometry frame coincides with the world frame at the first IMU sample. Raises
        ConfigError for rigs other than "wheeled".
        """
        if self._odom is None:
            raise ConfigError(f"wheel odometry exists only for the wheeled rig, not {self.spec.rig!r}")
        return self._odom.at(np.atleast_1d(np.asarray(t_ns, dtype=np.int64)))

    @property
    def velocity_world_vio(self) -> np.ndarray:
        """(N, 3) float64 VIO velocity estimates at the frames (finite differences), m / s."""
        p = self.T_world_body_vio[:, :3, 3]
        if len(p) < 2:
            return self.velocity_world_at(self.t_ns) * self.vio_scale
        t = self.t_ns.astype(np.float64) * 1e-9
        return np.gradient(p, t - t[0], axis=0)

    # -- rendering ----------------------------------------------------------------------------
    def render(self, i: int, K: np.ndarray, width: int, height: int, T_body_cam: np.ndarray, *,
               noise: bool = True) -> Render:
        """Render camera frame ``i`` for a camera mounted at ``T_body_cam`` (4, 4) (camera -> body).

        Args:
            i: frame index in [0, N).
            K: (3, 3) pinhole intrinsics in pixels for ``width`` x ``height`` (pixel centres at
                integer coordinates).
            noise: False skips sensor noise (exposure changes, blur and vignetting remain).
        Deterministic in (spec, i, camera): any order, any process.
        """
        T_world_cam = self._T_world_cam(i, T_body_cam)
        return self.render_pose(T_world_cam, K, width, height, int(self.t_ns[int(i)]), noise=noise,
                                frame_seed=int(i))

    def render_depth(self, i: int, K: np.ndarray, width: int, height: int, T_body_cam: np.ndarray) -> np.ndarray:
        """(H, W) float32 z-depth in metres of camera frame ``i``, 0 where no surface: the
        ``depth_m`` of :meth:`render` (same arguments), without shading the image."""
        from depthbench.synthetic import render

        T_world_cam = self._T_world_cam(i, T_body_cam)
        tau = float(self._tau(np.array([int(self.t_ns[int(i)])]))[0])
        return render.render_depth(self.world, T_world_cam, K, width, height, tau=tau, moving=self._moving)

    def _T_world_cam(self, i: int, T_body_cam: np.ndarray) -> np.ndarray:
        if not (0 <= int(i) < self.num_frames):
            raise ConfigError(f"render: frame {i} out of range [0, {self.num_frames})")
        T_body_cam = np.asarray(T_body_cam, dtype=np.float64)
        if T_body_cam.shape != (4, 4):
            raise ShapeError(f"T_body_cam: expected shape (4, 4), got {T_body_cam.shape}")
        return self.T_world_body[int(i)] @ T_body_cam

    def render_pose(self, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int, t_ns: int, *,
                    noise: bool = True, frame_seed: int = 0) -> Render:
        """Render an arbitrary view at time ``t_ns`` (moving objects and exposure follow ``t_ns``)."""
        from depthbench.synthetic import render

        tau = float(self._tau(np.array([t_ns]))[0])
        rng = np.random.default_rng([self.spec.seed, self.spec.trajectory_seed, int(frame_seed), 7919])
        return render.render_view(self.world, T_world_cam, K, width, height, tau=tau, params=self.spec.image,
                                  rng=rng if noise else None, moving=self._moving,
                                  exposure_seed=(self.spec.seed, self.spec.trajectory_seed))

    # -- sparse points ------------------------------------------------------------------------
    def sparse_points(self, i: int, render: Render, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """vio-sim landmarks in frame ``i``: uv (M, 2) float32 pixels, depth_m (M,) float32 (noisy).

        Corners of ``render.image``; the depths carry the VIO scale error, relative noise and
        outliers (``spec.sparse``). Deterministic in (spec, i).
        """
        from depthbench.synthetic import vio

        rng = np.random.default_rng([self.spec.seed, self.spec.trajectory_seed, int(i), 104729])
        return vio.sparse_points(render, K, self.spec.sparse, self.vio_scale, rng)

    def surface_points(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) float64 world points uniform over the static surfaces (a laser scan of the room)."""
        return self.world.sample_surface(int(n), rng)

    def with_spec(self, **changes) -> SyntheticSequence:
        """A new sequence whose spec differs in ``changes`` (dataclasses.replace)."""
        return SyntheticSequence(replace(self.spec, **changes))

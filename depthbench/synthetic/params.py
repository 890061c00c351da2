"""Parameters of the synthetic world, as frozen dataclasses validated on construction.

Every number that shapes the synthetic data lives here with its default and unit; nothing else
in ``depthbench.synthetic`` hides a tunable constant. ``docs/synthetic.md`` explains the models.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from depthbench.core.errors import ConfigError

__all__ = [
    "ImageParams",
    "ImuParams",
    "VioParams",
    "SparseParams",
    "OdometryParams",
    "MotionParams",
    "MovingObjectParams",
    "RIG_NAMES",
    "FAMILY_NAMES",
]

RIG_NAMES = ("mav", "wheeled", "handheld")
FAMILY_NAMES = (
    "euroc-vicon",
    "euroc-hall",
    "openloris-home",
    "openloris-corridor",
    "openloris-office",
    "openloris-market",
    "openloris-cafe",
    "scannet-room",
    "advio-mall",
)


def _nonneg(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ConfigError(f"{type(obj).__name__}.{name}: expected a finite number >= 0, got {value!r}")


def _positive(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{type(obj).__name__}.{name}: expected a finite number > 0, got {value!r}")


def _fraction(obj, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
            raise ConfigError(f"{type(obj).__name__}.{name}: expected a number in [0, 1], got {value!r}")


@dataclass(frozen=True)
class ImageParams:
    """Image formation: shading, exposure, optics and sensor noise.

    Radiance is linear; the sensor sees ``gain(t) * radiance``, adds noise, clips to [0, 1], applies
    the ``gamma`` curve and quantises to 8 bits.

    Attributes:
        ambient: ambient irradiance relative to the lights' mean contribution.
        auto_exposure: strength of the auto-exposure (0 = fixed exposure, 1 = the median linear
            level always equals ``exposure_target``).
        exposure_target: median linear level the auto-exposure aims at.
        exposure_log_std: standard deviation of the natural log of the auto-exposure gain over time
            (0.1 = gains of roughly +-10 %); the gain is a smooth random function of time.
        exposure_period_s: typical period of the exposure changes, seconds.
        frame_gain_jitter: independent per-frame gain jitter (relative std), e.g. flicker.
        vignetting: relative darkening at the image corner (cos^4-like falloff), 0 = none.
        blur_sigma_px: Gaussian optical blur at 480 rows (scaled with the image height), pixels.
        read_noise: sensor read noise std in linear [0, 1] units.
        shot_noise: shot-noise variance per unit of linear signal (variance = shot * signal).
        gamma: display gamma applied after noise.
        lod_bias: mip-level bias in octaves (negative = sharper, more aliasing).
        supersample_edges: reserved; single ray per pixel in this version.
    """

    ambient: float = 0.35
    auto_exposure: float = 0.6
    exposure_target: float = 0.2
    exposure_log_std: float = 0.12
    exposure_period_s: float = 4.0
    frame_gain_jitter: float = 0.005
    vignetting: float = 0.15
    blur_sigma_px: float = 0.6
    read_noise: float = 0.004
    shot_noise: float = 0.0015
    gamma: float = 2.2
    lod_bias: float = 0.0

    def __post_init__(self):
        _fraction(self, "auto_exposure")
        _positive(self, "exposure_target")
        _nonneg(self, "ambient", "exposure_log_std", "frame_gain_jitter", "blur_sigma_px", "read_noise",
                "shot_noise")
        _positive(self, "exposure_period_s", "gamma")
        _fraction(self, "vignetting")


@dataclass(frozen=True)
class ImuParams:
    """IMU sampling and noise (continuous-time densities, as in Kalibr / EuRoC ``imu0/sensor.yaml``).

    Defaults are the EuRoC ADIS16448 values. Discrete white noise has std ``density / sqrt(dt)``;
    the biases follow random walks with per-step std ``random_walk * sqrt(dt)``, starting from a
    random initial bias of std ``*_bias_init``.

    Attributes:
        rate_hz: sample rate, Hz.
        gyro_noise_density: rad / s / sqrt(Hz).
        gyro_random_walk: rad / s^2 / sqrt(Hz).
        accel_noise_density: m / s^2 / sqrt(Hz).
        accel_random_walk: m / s^3 / sqrt(Hz).
        gyro_bias_init: std of the initial gyro bias, rad / s.
        accel_bias_init: std of the initial accelerometer bias, m / s^2.
        gravity_m_s2: magnitude of gravity (world z is up).
        lead_s: IMU data starts this long before the first camera frame (the rig is still for the
            first ``still_s`` of it).
        tail_s: IMU data ends this long after the last camera frame.
    """

    rate_hz: float = 200.0
    gyro_noise_density: float = 1.6968e-04
    gyro_random_walk: float = 1.9393e-05
    accel_noise_density: float = 2.0000e-3
    accel_random_walk: float = 3.0000e-3
    gyro_bias_init: float = 0.005
    accel_bias_init: float = 0.05
    gravity_m_s2: float = 9.81
    lead_s: float = 1.5
    tail_s: float = 0.5

    def __post_init__(self):
        _positive(self, "rate_hz", "gravity_m_s2")
        _nonneg(self, "gyro_noise_density", "gyro_random_walk", "accel_noise_density", "accel_random_walk",
                "gyro_bias_init", "accel_bias_init", "lead_s", "tail_s")


@dataclass(frozen=True)
class SparseParams:
    """Simulated SLAM landmarks seen in one frame (the ``vio-sim`` sparse source).

    Corners come from ``cv2.goodFeaturesToTrack`` on the rendered grey image; each keeps the true
    depth times the VIO scale, times ``1 + depth_noise_rel * N(0, 1)``; a fraction of them are
    outliers whose depth is multiplied by a log-uniform factor in ``outlier_factor_range``.

    Attributes:
        max_points, min_points: bounds on the number of corners (the quality threshold is lowered
            until ``min_points`` are found or nothing more is found).
        quality_level: goodFeaturesToTrack quality level.
        min_distance_frac: minimum corner spacing as a fraction of the image width.
        depth_noise_rel: relative depth noise std.
        outlier_fraction: fraction of points that are outliers.
        outlier_factor_range: (low, high) multiplicative range of outlier depths.
        max_depth_m: points farther than this are dropped (VIO does not triangulate them).
    """

    max_points: int = 200
    min_points: int = 50
    quality_level: float = 0.01
    min_distance_frac: float = 0.012
    depth_noise_rel: float = 0.03
    outlier_fraction: float = 0.05
    outlier_factor_range: tuple[float, float] = (0.5, 2.0)
    max_depth_m: float = 20.0

    def __post_init__(self):
        if not (isinstance(self.max_points, int) and isinstance(self.min_points, int)
                and 0 < self.min_points <= self.max_points):
            raise ConfigError(f"SparseParams: need 0 < min_points <= max_points, got {self.min_points}, "
                              f"{self.max_points}")
        _positive(self, "quality_level", "min_distance_frac", "max_depth_m")
        _nonneg(self, "depth_noise_rel")
        _fraction(self, "outlier_fraction")
        lo, hi = self.outlier_factor_range
        if not (0 < lo < hi):
            raise ConfigError(f"SparseParams.outlier_factor_range: expected 0 < low < high, got {lo}, {hi}")


@dataclass(frozen=True)
class VioParams:
    """Simulated visual-inertial odometry (the ``vio-sim`` pose source).

    VIO pose k: ``p = p0 + Rz(yaw_k) s (p_true - p0) + d_k``, ``R = Rz(yaw_k) R_true Exp(j_k)``,
    where p0 is the first frame's true position, ``s = 1 + scale_error``, ``d_k`` integrates an
    Ornstein-Uhlenbeck velocity error and ``yaw_k`` integrates an OU yaw-rate error; ``j_k`` is
    white rotation jitter and white translation jitter is added to ``p``.

    Attributes:
        scale_error: metric scale error (0.01 = VIO distances 1 % too long); None draws a value of
            magnitude in [0.005, 0.015] with a random sign per sequence.
        drift_velocity_std: stationary std of the velocity error, m / s (per axis; z uses half).
        drift_correlation_s: correlation time of the velocity error, s.
        yaw_rate_std_deg_s: stationary std of the yaw-rate error, deg / s.
        yaw_correlation_s: correlation time of the yaw-rate error, s.
        translation_jitter_m: white per-frame position noise std, m.
        rotation_jitter_deg: white per-frame rotation noise std (per axis), degrees.
    """

    scale_error: float | None = None
    drift_velocity_std: float = 0.004
    drift_correlation_s: float = 5.0
    yaw_rate_std_deg_s: float = 0.01
    yaw_correlation_s: float = 10.0
    translation_jitter_m: float = 0.0007
    rotation_jitter_deg: float = 0.03

    def __post_init__(self):
        if self.scale_error is not None and not (-0.5 < self.scale_error < 0.5):
            raise ConfigError(f"VioParams.scale_error: expected a value in (-0.5, 0.5), got {self.scale_error}")
        _nonneg(self, "drift_velocity_std", "yaw_rate_std_deg_s", "translation_jitter_m", "rotation_jitter_deg")
        _positive(self, "drift_correlation_s", "yaw_correlation_s")


@dataclass(frozen=True)
class OdometryParams:
    """Wheel odometry of the wheeled rig: planar dead reckoning from noisy speed and yaw rate.

    Attributes:
        speed_scale_error: relative error of the wheel speed (wheel radius error); None draws one of
            magnitude in [0.01, 0.03] per sequence.
        yaw_rate_scale_error: relative error of the yaw rate (track width error); None draws one of
            magnitude in [0.01, 0.04].
        yaw_rate_bias_deg_s: constant yaw-rate bias, deg / s.
        speed_noise: white speed noise std, m / s (per 200 Hz sample).
        yaw_rate_noise_deg_s: white yaw-rate noise std, deg / s (per 200 Hz sample).
    """

    speed_scale_error: float | None = None
    yaw_rate_scale_error: float | None = None
    yaw_rate_bias_deg_s: float = 0.05
    speed_noise: float = 0.01
    yaw_rate_noise_deg_s: float = 0.5

    def __post_init__(self):
        for name in ("speed_scale_error", "yaw_rate_scale_error"):
            v = getattr(self, name)
            if v is not None and not (-0.5 < v < 0.5):
                raise ConfigError(f"OdometryParams.{name}: expected a value in (-0.5, 0.5), got {v}")
        _nonneg(self, "speed_noise", "yaw_rate_noise_deg_s")


@dataclass(frozen=True)
class MotionParams:
    """Shape of the trajectory; None means the rig's / family's default.

    Attributes:
        speed_m_s: nominal speed along the path.
        yaw_amplitude_deg: amplitude of the look-around yaw on top of the path direction.
        yaw_period_s: period of the look-around yaw.
        pitch_deg: mean camera pitch (negative = looking down).
        height_m: (low, high) range of the body height (MAV) or the hand height (handheld).
        still_s: the rig is still for this long at the start of the IMU data.
        clearance_m: minimum distance from the rig to any obstacle in plan view.
        speed_variation: relative amplitude of the slow changes of the nominal speed (0.2 = about
            +-20 %; default 0.2, wheeled 0.1).
        accel_m_s2: largest speed-up along the path, m / s^2 (braking: 1.5 times as much; default 1.0).
        lateral_accel_m_s2: largest lateral acceleration in turns, m / s^2: the speed drops where
            the path curves (default: mav 1.0, wheeled 0.3, handheld 0.8).
        turn_rate_deg_s: largest rate of turn of the path direction, deg / s (default: mav 40,
            wheeled 29, handheld 52).
        yaw_lowpass_s: the heading (the yaw before the look-around) follows the path direction
            through a Gaussian low-pass of this standard deviation in time, seconds: a multirotor
            need not point where it flies. None: only the 0.3 m low-pass along the path.
        attitude_wobble_deg: MAV only: amplitude of small, quick yaw, pitch and roll wobbles (periods
            0.8-2.5 s) on top of the flight attitude, as a multirotor's attitude control makes
            them, degrees (default 0 = none).
    """

    speed_m_s: float | None = None
    yaw_amplitude_deg: float | None = None
    yaw_period_s: float | None = None
    pitch_deg: float | None = None
    height_m: tuple[float, float] | None = None
    still_s: float = 0.5
    clearance_m: float | None = None
    speed_variation: float | None = None
    accel_m_s2: float | None = None
    lateral_accel_m_s2: float | None = None
    turn_rate_deg_s: float | None = None
    yaw_lowpass_s: float | None = None
    attitude_wobble_deg: float = 0.0

    def __post_init__(self):
        if self.speed_variation is not None and not (math.isfinite(self.speed_variation)
                                                     and 0 <= self.speed_variation < 0.6):
            raise ConfigError(f"MotionParams.speed_variation: expected a number in [0, 0.6) or None, got "
                              f"{self.speed_variation!r}")
        for name in ("speed_m_s", "yaw_period_s", "clearance_m", "accel_m_s2", "lateral_accel_m_s2",
                     "turn_rate_deg_s", "yaw_lowpass_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ConfigError(f"MotionParams.{name}: expected a number > 0 or None, got {v!r}")
        if self.height_m is not None and not (0 <= self.height_m[0] <= self.height_m[1]):
            raise ConfigError(f"MotionParams.height_m: expected (low, high) with 0 <= low <= high, got "
                              f"{self.height_m}")
        _nonneg(self, "still_s", "attitude_wobble_deg")


@dataclass(frozen=True)
class MovingObjectParams:
    """Objects that move through the scene (people, trolleys), so that auto-masking matters.

    Attributes:
        count: number of moving objects; None = the family's default (0 in static rooms).
        speed_m_s: (low, high) walking speed range.
        min_camera_distance_m: their paths are resampled until they stay this far from the rig.
    """

    count: int | None = None
    speed_m_s: tuple[float, float] = (0.4, 1.2)
    min_camera_distance_m: float = 0.8

    def __post_init__(self):
        if self.count is not None and not (isinstance(self.count, int) and 0 <= self.count <= 20):
            raise ConfigError(f"MovingObjectParams.count: expected an int in [0, 20] or None, got {self.count!r}")
        if not (0 < self.speed_m_s[0] <= self.speed_m_s[1]):
            raise ConfigError(f"MovingObjectParams.speed_m_s: expected 0 < low <= high, got {self.speed_m_s}")
        _nonneg(self, "min_camera_distance_m")


def default_field(factory):
    """``dataclasses.field`` with a default factory (keeps the spec definition short)."""
    return field(default_factory=factory)

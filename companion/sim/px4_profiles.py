"""The two PX4 SITL profiles the project flies (docs/px4.md, "Two profiles"): the PX4
parameters each starts with, and how far its EKF may be from SIH's truth there (the tests'
allowances, the margin the app's filter needs). ``sim/px4_sitl.py`` starts PX4 with them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent


@dataclass(frozen=True)
class EstimatorAllowance:
    """How far PX4's EKF may be from SIH's truth in a profile: the tests' allowances on
    truth judgements, and the margin the app's filter needs for it (docs/px4.md)."""

    estimator_error_m: float
    estimator_height_error_m: float
    estimator_velocity_error_m_s: float
    # The app's cbf.obstacle_speed_margin_m_s for this profile.
    obstacle_speed_margin_m_s: float


PROFILES = {
    # On the simulated LiDAR-inertial odometry: EKF2 within 1-3 cm of the truth hovering
    # (docs/px4.md, "Flying without GPS"); the odometry's own drift is 0.3% of the distance
    # flown (6 cm over a 20 m hallway).
    "external_odometry": EstimatorAllowance(0.1, 0.1, 0.1, 0.0),
    # SIH's GPS and magnetometer, measured in PX4's own Hold: horizontal std 0.2-0.3 m,
    # height 0.1-0.2 m, peaks ~0.5 m; in the app's flights on a busy machine its height
    # 0.19-0.54 m below the truth (about 0.7 m in a CI run); its velocity 0.25 m/s rms in
    # Hold, 0.48 flying steps. The margin: flying at a wall beside a campaign the LiDAR saw
    # the wall approach at about 0.4 m/s while the EKF said the vehicle stood still; with
    # 0.3 three of three runs kept 0.47-0.90 m, without it one in four touched.
    "gps": EstimatorAllowance(0.5, 0.8, 0.7, 0.3),
}

EXTERNAL_ODOMETRY_PARAMS = ROOT / "config" / "px4" / "external_odometry.params"
# SIH's own GPS and magnetometer, switched off for the external-odometry profile (a vehicle
# has none to switch off: SYS_HAS_GPS/MAG in the parameter file say so).
SIH_SENSORS_OFF = {"SENS_EN_GPSSIM": 0, "SENS_EN_MAGSIM": 0}
# SIH's IMU is far noisier than EKF2's defaults assume: sih.cpp adds white noise of
# 0.5 / 1.7 / 1.4 m/s^2 (body x/y/z) to each 250 Hz accelerometer sample and 0.14 / 0.07 /
# 0.03 rad/s to each gyro sample, against EKF2_ACC_NOISE 0.35 and EKF2_GYR_NOISE 0.015.
# Told so, EKF2 leans on the odometry instead of integrating that noise, and its output
# predictor (which carries the fused state forward on the IMU alone, EKF2_TAU_*) tracks the
# fused state more tightly. Measured with scripts/px4_hold_probe.py (docs/px4.md, "Holding
# position"): the app's hover std on the truth 0.032 / 0.057 m (N/E) with PX4's defaults,
# 0.028 / 0.043 with the noises, 0.015 / 0.019 with the output predictor's time constants
# too (and a 100 ms fusion horizon; 0.013 / 0.017 with the parameter file's 50); EKF2's
# velocity error in a 1 m/s step 0.018 / 0.064 / 0.037 -> 0.012 / 0.041 / 0.028 m/s rms
# (N/E/D, the 100 ms horizon). The simulator's
# IMU, not the vehicle's (a VN-100 is two orders quieter): these stay out of
# config/px4/external_odometry.params.
SIH_IMU_TUNING = {
    "EKF2_ACC_NOISE": 1.0, "EKF2_GYR_NOISE": 0.03, "EKF2_TAU_VEL": 0.05, "EKF2_TAU_POS": 0.1,
}  # fmt: skip


def read_params_file(path: Path) -> dict[str, str]:
    """NAME -> value of a QGroundControl parameter file (tab-separated, # comments)."""
    params = {}
    for line in path.read_text().splitlines():
        fields = line.split("\t")
        if line.startswith("#") or len(fields) != 5:
            continue
        params[fields[2]] = fields[3]
    return params

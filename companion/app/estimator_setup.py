"""Whether PX4's estimator is set up for the odometry the app is configured with, from the
EKF2 parameters PX4 reports at connect (pure: the parameters come in, a reason goes out).

A mismatch refuses auto and operator engage (the pilot's own Offboard switch still hands
over: refusing to filter a vehicle that already flies would not make it safer), with the
reason in the log, the status and ``systemctl status``. The parameter file for the vehicle
with external odometry: config/px4/external_odometry.params (docs/px4.md).
"""

from __future__ import annotations

# EKF2_EV_CTRL's bits (PX4's EKF2 parameters)
EV_HORIZONTAL_POSITION, EV_VERTICAL_POSITION, EV_VELOCITY, EV_YAW = 1, 2, 4, 8
GPS_FUSION_BITS = 0b111  # EKF2_GPS_CTRL: lon/lat, altitude, 3D velocity
MAG_NONE = 5  # EKF2_MAG_TYPE
HEIGHT_REFERENCE_VISION = 3  # EKF2_HGT_REF

PARAMETERS = ("EKF2_EV_CTRL", "EKF2_GPS_CTRL", "EKF2_MAG_TYPE", "EKF2_HGT_REF")


def estimator_setup_problem(params: dict[str, int | None], external_odometry: bool) -> str | None:
    """Why PX4's EKF2 parameters do not fit the configured odometry source, or None."""
    missing = [name for name in PARAMETERS if params.get(name) is None]
    if missing:
        return f"PX4 did not report {', '.join(missing)}: its estimator setup is unknown"
    ev, gps = params["EKF2_EV_CTRL"], params["EKF2_GPS_CTRL"]
    if external_odometry:
        needed = EV_HORIZONTAL_POSITION | EV_VERTICAL_POSITION
        if ev & needed != needed:
            return (
                f"external_odometry is enabled but PX4's EKF2_EV_CTRL is {ev}: it does not fuse "
                "the odometry's position (bits 0 and 1; config/px4/external_odometry.params)"
            )
        if params["EKF2_MAG_TYPE"] != MAG_NONE and ev & EV_YAW:
            return (
                f"EKF2_EV_CTRL fuses the odometry's yaw while EKF2_MAG_TYPE is "
                f"{params['EKF2_MAG_TYPE']}: two headings; set EKF2_MAG_TYPE 5 (none)"
            )
        return None
    if gps & GPS_FUSION_BITS == 0 and ev == 0:
        return (
            "PX4 fuses neither GPS (EKF2_GPS_CTRL 0) nor external odometry (EKF2_EV_CTRL 0): "
            "it has no position; configure external_odometry or PX4's GPS"
        )
    if gps & GPS_FUSION_BITS == 0:
        return (
            f"PX4 fuses no GPS and expects external odometry (EKF2_EV_CTRL {ev}), but the app "
            "has no external_odometry configured: nothing feeds it"
        )
    return None


def origin_problem(origin: tuple[float, float, float] | None) -> str | None:
    """An EKF origin at a real altitude, with external odometry: a gap in the odometry then
    resets the EKF's height by that altitude (measured on PX4 SITL: +489 m, docs/px4.md)."""
    if origin is not None and abs(origin[2]) > 1.0:
        return (
            f"PX4's EKF origin is at altitude {origin[2]:.1f} m: an odometry gap would reset "
            "its height by that much; restart PX4 so the app sets it at altitude 0"
        )
    return None

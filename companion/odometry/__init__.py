"""External odometry: a LiDAR-inertial or visual odometry's ``nav_msgs/Odometry`` over Zenoh,
checked and converted to PX4's frames, and handed to PX4's EKF2 (docs/px4.md, "Flying
without GPS").

``message`` decodes the ROS message, ``frames`` converts ROS ENU/FLU to PX4's NED/FRD through
the configured extrinsic, ``gate`` refuses what must not reach the EKF and counts the
source's relocalisations as resets, ``mavlink`` writes ODOMETRY's fields; ``forwarder``
runs them on each sample, on a thread of its own.
"""

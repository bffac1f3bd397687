"""Perception: LiDAR point clouds to the obstacle set the filter sees.

``pointcloud`` decodes PointCloud2 (CDR) and filters the returns, ``cloud_keys`` names the
Zenoh keys they arrive on, ``transform`` places a scan in the world at its stamp,
``voxel_map`` keeps the Open3D voxel grid, ``selection`` and ``blind_cone`` choose what the
filter is handed, ``worker`` runs that pipeline on the newest cloud, and ``process`` runs the
worker in a child process of its own (``build.py`` builds it from the configuration).
No part of it knows the control loop; it hands over immutable ``ObstacleSet`` values.
"""

"""The overhead camera, ROS-free.

Camera model and calibration, a synthetic renderer, marker detection, tracking by position and
tracking metrics.
"""

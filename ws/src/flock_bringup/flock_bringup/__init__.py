"""Bring-up of the simulated ROS 2 graph: ``GraphConfig``, its node command lines, supervision, discovery."""

"""Worlds (YAML), geometry, kinematics and the sensing emulation.

The sensing emulation (poses in; range/bearing, goal bearing, IR and odometry out) is what the
simulator node and the tracker node both call.
"""

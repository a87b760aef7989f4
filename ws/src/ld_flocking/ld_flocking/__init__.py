"""Leaderless distributed (LD) flocking controller: parameters, control law and ROS node."""

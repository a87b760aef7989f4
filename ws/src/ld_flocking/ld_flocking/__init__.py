"""The robot side: one robot's LD controller as a ROS 2 node (the law itself is flocking_core.ld)."""

# Open100: 100 robots at the paper's robot density, for the ROS graph at scale (flock bench ros --robots 100).
# The paper's arena (6.7 m) and start and goal areas (1.5 m) scaled by sqrt(100 / 10), no obstacles: the same
# world as `flock bench scale`'s 100-robot one. World frame: origin at the outer corner of A, metres (REP-103).
name: open100
description: Open square arena of 21.19 m, 100 robots, start area A and goal area B (4.74 m) in opposite corners.
arena_side: 21.187
robots: 100
start_area: {corner: [0.0, 0.0], size: 4.743}
goal_area: {corner: [16.444, 16.444], size: 4.743}
cylinders: []
segments: []

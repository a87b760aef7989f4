# Obs1: cylinders twice an agent's size (0.48 m diameter) scattered between A and B.
# World frame: origin at the outer corner of A, x and y along the walls, metres (REP-103).
name: obs1
description: Square arena, start area A and goal area B in opposite corners, eight cylinders between them.
arena_side: 6.7
robots: 10
start_area: {corner: [0.0, 0.0], size: 1.5}
goal_area: {corner: [5.2, 5.2], size: 1.5}
cylinders:
  - {x: 2.1, y: 2.1, radius: 0.24}
  - {x: 3.0, y: 1.6, radius: 0.24}
  - {x: 1.6, y: 3.0, radius: 0.24}
  - {x: 4.7, y: 2.0, radius: 0.24}
  - {x: 2.0, y: 4.7, radius: 0.24}
  - {x: 5.0, y: 3.6, radius: 0.24}
  - {x: 3.6, y: 5.0, radius: 0.24}
  - {x: 4.7, y: 4.7, radius: 0.24}
segments: []

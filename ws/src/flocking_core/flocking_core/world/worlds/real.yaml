# The real-robot arena of the paper: the same 6.7 m square with a single obstacle in the centre.
name: real
description: Real-robot arena, one cylinder in the centre.
arena_side: 6.7
robots: 10
start_area: {corner: [0.0, 0.0], size: 1.5}
goal_area: {corner: [5.2, 5.2], size: 1.5}
cylinders:
  - {x: 3.35, y: 3.35, radius: 0.24}
segments: []

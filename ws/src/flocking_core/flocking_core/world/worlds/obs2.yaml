# Obs2: Obs1 plus a three-sided barrier across the diagonal, open towards A (robots can be trapped in it).
# The barrier is a cup: a 1.8 m back wall perpendicular to the A-B diagonal and two 1.0 m arms reaching towards A.
name: obs2
description: Obs1 plus a three-sided barrier that blocks the direct path from A to B, open towards A.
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
segments:
  - {start: [3.264, 4.536], end: [4.536, 3.264], thickness: 0.06}
  - {start: [3.264, 4.536], end: [2.557, 3.829], thickness: 0.06}
  - {start: [4.536, 3.264], end: [3.829, 2.557], thickness: 0.06}

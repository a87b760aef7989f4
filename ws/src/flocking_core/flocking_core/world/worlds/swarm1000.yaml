# A world for big swarms: 1,000 robots at the paper's robot density in A (15 m x 15 m, about 2.25 m^2 per
# 10 robots as in the 1.5 m A of obs1/obs2), a 40 m arena, 39 cylinders of the paper's obstacle size
# (0.48 m diameter) scattered between A and B, and a three-sided barrier across the diagonal, open towards A
# (obs2's cup scaled by 4). Seeded layout (numpy default_rng(13)); see docs/SCALE.md.
name: swarm1000
description: 1,000 robots in a 40 m arena; 39 cylinders and a three-sided barrier between A and B.
arena_side: 40.0
robots: 1000
start_area: {corner: [0.0, 0.0], size: 15.0}
goal_area: {corner: [25.0, 25.0], size: 15.0}
cylinders:
  - {x: 31.82, y: 10.93, radius: 0.24}
  - {x: 3.93, y: 36.97, radius: 0.24}
  - {x: 24.32, y: 1.1, radius: 0.24}
  - {x: 11.88, y: 31.92, radius: 0.24}
  - {x: 4.13, y: 17.65, radius: 0.24}
  - {x: 32.07, y: 16.53, radius: 0.24}
  - {x: 20.67, y: 5.45, radius: 0.24}
  - {x: 31.93, y: 19.92, radius: 0.24}
  - {x: 38.21, y: 21.46, radius: 0.24}
  - {x: 2.14, y: 23.76, radius: 0.24}
  - {x: 37.76, y: 5.46, radius: 0.24}
  - {x: 9.48, y: 21.91, radius: 0.24}
  - {x: 28.45, y: 22.0, radius: 0.24}
  - {x: 29.09, y: 13.19, radius: 0.24}
  - {x: 26.07, y: 18.32, radius: 0.24}
  - {x: 5.74, y: 23.97, radius: 0.24}
  - {x: 21.96, y: 36.28, radius: 0.24}
  - {x: 21.13, y: 25.86, radius: 0.24}
  - {x: 17.68, y: 1.06, radius: 0.24}
  - {x: 16.92, y: 16.2, radius: 0.24}
  - {x: 23.79, y: 8.11, radius: 0.24}
  - {x: 31.07, y: 7.14, radius: 0.24}
  - {x: 13.18, y: 26.32, radius: 0.24}
  - {x: 32.55, y: 4.08, radius: 0.24}
  - {x: 22.01, y: 14.44, radius: 0.24}
  - {x: 16.16, y: 38.54, radius: 0.24}
  - {x: 15.26, y: 30.71, radius: 0.24}
  - {x: 18.31, y: 27.04, radius: 0.24}
  - {x: 19.19, y: 34.94, radius: 0.24}
  - {x: 21.26, y: 10.87, radius: 0.24}
  - {x: 25.16, y: 13.87, radius: 0.24}
  - {x: 37.16, y: 17.6, radius: 0.24}
  - {x: 23.14, y: 23.22, radius: 0.24}
  - {x: 2.63, y: 29.26, radius: 0.24}
  - {x: 7.82, y: 29.53, radius: 0.24}
  - {x: 11.82, y: 19.87, radius: 0.24}
  - {x: 12.07, y: 36.28, radius: 0.24}
  - {x: 21.0, y: 1.15, radius: 0.24}
  - {x: 25.19, y: 5.41, radius: 0.24}
segments:
  - {start: [18.454, 23.546], end: [23.546, 18.454], thickness: 0.24}
  - {start: [18.454, 23.546], end: [15.626, 20.717], thickness: 0.24}
  - {start: [23.546, 18.454], end: [20.717, 15.626], thickness: 0.24}

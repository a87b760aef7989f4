# issue 14 modelling variant of obs2.yaml (docs/FINDINGS.md); cylinders as in obs2.
name: obs2_near
description: Obs2 with the barrier moved 0.8 m towards A along the diagonal (issue
  14 variant).
arena_side: 6.7
robots: 10
start_area:
  corner:
  - 0.0
  - 0.0
  size: 1.5
goal_area:
  corner:
  - 5.2
  - 5.2
  size: 1.5
cylinders:
- x: 2.1
  y: 2.1
  radius: 0.24
- x: 3.0
  y: 1.6
  radius: 0.24
- x: 1.6
  y: 3.0
  radius: 0.24
- x: 4.7
  y: 2.0
  radius: 0.24
- x: 2.0
  y: 4.7
  radius: 0.24
- x: 5.0
  y: 3.6
  radius: 0.24
- x: 3.6
  y: 5.0
  radius: 0.24
- x: 4.7
  y: 4.7
  radius: 0.24
segments:
- start:
  - 2.698
  - 3.97
  end:
  - 3.97
  - 2.698
  thickness: 0.06
- start:
  - 2.698
  - 3.97
  end:
  - 1.991
  - 3.263
  thickness: 0.06
- start:
  - 3.97
  - 2.698
  end:
  - 3.263
  - 1.991
  thickness: 0.06

# A tiny experiment for tests and a quick look: 2 conditions x 2 runs x 2 cycles, short trials,
# coarse grids, small evaluations. Every feature of paper.yaml is exercised.
name: smoke
description: Smoke test of the optimiser, runner, store and report.
seed: 7
runs: 2
timeout: 40.0
optimizer: {cycles: 2, eta: 0.05, gamma: 0.05, epsilon: 3, max_iterations: 8, eval_trials: 4}
conditions:
  - {name: Obs1NF, world: obs1, theta: 0.0}
  - {name: Obs2F,  world: obs2, theta: F}
grids:
  V: [0.1, 0.2, 0.3]
  N: [0, 4, 8]
  C: [0.5, 1.0]
  M: [1.0, 2.5]
  K0: [0.03, 0.11]
  K1: [0.5, 2.0]
  K2: [0.0, 1.0]
  P: {min: 0.5, max: 2.5, points: 3}

# Beyond the paper (issue 4): the same racing optimiser applied to LD, to a flock-centring-only
# controller (LD without the dCoM alignment term) and to Reynolds boids, on the paper's 4
# conditions, and the racing optimiser against Optuna TPE and random search at equal trial budgets
# (on the LD conditions; baselines on all 12 conditions would triple the compute).
#   flock optimize --experiment beyond && flock report results/beyond.sqlite
# About 16 min of a 2-core machine per run index (12 races + 8 baseline runs); `--runs N` runs only
# runs 0..N-1 and a later, larger --runs resumes from there.
name: beyond
description: LD vs centring vs boids, racing vs TPE vs random search, at equal trial budgets.
seed: 20070411
runs: 10
timeout: 600.0
optimizer: {cycles: 10, eta: 0.05, gamma: 0.05, epsilon: 10, max_iterations: 30, eval_trials: 30}  # as paper.yaml
runner: {lookahead: auto}
controllers: [ld, centring, boids]   # conditions are named Obs1NF, Obs1NF-centring, Obs1NF-boids, ...
conditions:
  - {name: Obs1NF, world: obs1, theta: 0.0}
  - {name: Obs1F,  world: obs1, theta: F}
  - {name: Obs2NF, world: obs2, theta: 0.0}
  - {name: Obs2F,  world: obs2, theta: F}
baselines:
  methods: [tpe, random]
  budget: match              # the trials the racing run of the same condition and run used
  trials_per_suggestion: 10  # each suggested set is scored by the mean cost of 10 trials
  batch: 8                   # suggestions asked at once (TPE with constant liar)
  controllers: [ld]          # baselines for the LD conditions only

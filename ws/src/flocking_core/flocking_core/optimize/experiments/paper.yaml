# The paper's optimisation experiment (SPEC section 4, paper section III-B / IV-A):
# 4 conditions x 10 runs x 10 cycles, eta = gamma = 0.05, epsilon = 10.
#   flock optimize --experiment paper          # results/paper.sqlite, resumable
#   flock report results/paper.sqlite
name: paper
description: Off-line optimisation of the 8 LD parameters, Obs1/Obs2 with and without failures.
seed: 20070410            # experiment seed: every trial seed and initial set derives from it
runs: 10                  # optimisation runs per condition
timeout: 600.0            # s of simulated time per trial (SPEC section 3)

optimizer:
  cycles: 10              # cycles per run (cycle 0 = the random initial set)
  # eta: eq. 9 applied literally (race.py): with y = -C < 0, (1 - eta)*P_max = P_max + eta*|P_max|, so a
  # point goes once its gap to the best, P_max - mean_i, exceeds D - eta*|P_max|, and the race ends (best
  # mean) as soon as D < eta*|P_max| (every other point goes at once; at D = eta*|P_max| all but exact ties).
  # It is not "stop once the rest are within 5 % of the best" (that reading is optimizer.eta_rule: intent).
  eta: 0.05
  gamma: 0.05             # significance of the Tukey HSD critical difference
  epsilon: 10             # iterations before the first elimination test (tests once j > epsilon)
  # Iteration cap for ties (not in the paper); a capped race picks the best mean and is reported.
  # Measured in the full experiment (docs/paper_report, "How the races ended"): the eta rule ends most
  # races early, Obs1NF at a median of 11 iterations (the first test) and none at the cap; the cap ends
  # 0/800 Obs1NF, 121/800 Obs1F, 30/800 Obs2NF and 503/800 Obs2F races, where timeouts make the cost
  # heavy-tailed and D stays at 0.3-0.6 x |P_max|.
  max_iterations: 30
  eval_trials: 30         # trials of the per-cycle evaluation

# theta: failure probability per robot per failure period (1 s). "F" = the F condition's
# documented default, flocking_core.trial.task.F_DEFAULT_THETA (0.005); 0 = no failures (NF).
conditions:
  - {name: Obs1NF, world: obs1, theta: 0.0}
  - {name: Obs1F,  world: obs1, theta: F}
  - {name: Obs2NF, world: obs2, theta: 0.0}
  - {name: Obs2F,  world: obs2, theta: F}

# Results do not depend on these; they only shape the batches. lookahead auto: after epsilon a race
# asks ceil(8 / racing runs) iterations at once (speculative): a lone run (flock bench optimize)
# asks 8 and still fills the engine (~3-8 % wasted trials), the full experiment asks 1.
runner: {lookahead: auto, chunk_size: 2048}

# Design grids: flocking_core.ld.params.DEFAULT_GRIDS (linear within PARAM_BOUNDS; N = 0..9).
# Override one parameter with a list or a linear {min, max, points}, e.g.
# grids:
#   P: {min: 0.1, max: 3.0, points: 7}

# The cost of a timed-out trial (issue 25): paper = eq. 1 alone (T = the timeout, the default);
# distance_to_goal adds alpha * timeout * R / R0, the robots' remaining share of the way to B
# (optimize/README.md, docs/FINDINGS.md).
# task: {timeout_cost: paper}

"""Trial manager: failures, end condition, cost, the flock CLI and the off-line optimiser."""

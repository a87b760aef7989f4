"""The simulated swarm in containers: one image, a role per container (``role``), compose files (``compose``)."""

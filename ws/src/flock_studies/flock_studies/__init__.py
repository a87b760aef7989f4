"""Studies behind ``flock study NAME``: the paper's findings, fidelity (engine, pybullet, lab), the graph at scale."""

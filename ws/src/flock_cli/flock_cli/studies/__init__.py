"""Studies run through the engine or the ROS graph: the fidelity study and the real-robot protocol."""

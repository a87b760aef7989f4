"""The lab view node: TF, RViz markers and a Foxglove WebSocket view of the robots, the arena and the trial."""

"""The top layer: the ``flock`` command line, graph bring-up, benchmarks and studies."""

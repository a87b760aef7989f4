"""Batch simulator of a differential-drive robot swarm, standing in for the overhead tracker."""

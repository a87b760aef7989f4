"""The simulator node: a world on a physics backend, standing in for the overhead camera tracker."""

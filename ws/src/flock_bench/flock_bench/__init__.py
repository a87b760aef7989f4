"""Benchmarks behind ``flock bench TARGET``; each returns its figures as a mapping (printed as one JSON line)."""

"""Testbeds standing in for a lab's network: the swarm in containers (``containers``), the emulated LAN (``lan``)."""

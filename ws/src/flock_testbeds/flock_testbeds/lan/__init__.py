"""A radio LAN on one machine: network namespaces on a private bridge, random packet loss, link cuts.

``netns.Lan`` builds the network (root and ``ip netns`` needed), ``driver`` runs trials from inside the
workstation's namespace, ``graph`` starts the workstation's and the robots' processes, ``bench_lan`` is
``flock bench lan``.
"""

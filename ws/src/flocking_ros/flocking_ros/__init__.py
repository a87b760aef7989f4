"""The one ROS adapter shared by every node and the client: QoS, stamps, conversions, parameters."""

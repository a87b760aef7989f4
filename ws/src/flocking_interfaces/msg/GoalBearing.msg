# Bearing of the goal area B as sensed by one robot for one sensory cycle.
std_msgs/Header header

# Goal bearing (rad), robot frame (x forward, y left), CCW positive, in (-pi, pi].
float64 bearing

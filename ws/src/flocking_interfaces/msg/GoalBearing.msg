# Bearing of the goal area B as sensed by one robot for one sensory cycle.
std_msgs/Header header

# Goal bearing (rad), robot frame (x forward, y left), CCW positive, in (-pi, pi].
float64 bearing
# The same bearing as a unit vector (x forward, y left; (0, 0) at the goal's centre), used as it
# is when has_vector is true (see RangeBearingArray.bearing_x).
bool has_vector
float64 x
float64 y

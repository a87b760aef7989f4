# Bearing of the goal area B as sensed by one robot for one sensory cycle.
std_msgs/Header header

# Goal bearing (rad), robot frame (x forward, y left), CCW positive, in (-pi, pi].
float64 bearing
# The same bearing as a unit vector (x forward, y left; (0, 0) at the goal's centre), used as it
# is when has_vector is true (see RangeBearingArray.bearing_x).
bool has_vector
float64 x
float64 y
# Trial this reading belongs to (the trial manager's id from /trial/current; 0 = outside any trial).
# An LD node refuses (and counts) readings of any trial but the current one.
uint32 trial

# Planar odometry pose of one robot for one sensory cycle (odom frame = world frame in simulation).
# Used instead of nav_msgs/Odometry because the quaternion round trip changes the heading's last
# bits, which the flock's dynamics amplify (ground truth is also published as geometry_msgs/PoseArray).
std_msgs/Header header

# Position (m).
float64 x
float64 y
# Heading (rad), CCW from +x; not wrapped (as integrated).
float64 heading
# Trial this reading belongs to (the trial manager's id from /trial/current; 0 = outside any trial).
# An LD node refuses (and counts) readings of any trial but the current one.
uint32 trial

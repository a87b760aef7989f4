# Short-range IR distance sensors of one robot for one sensory cycle (Sharp GP2D02-like).
# range[i] and angle[i] describe the same sensor; both arrays have one entry per sensor.
std_msgs/Header header

# Measured distance per sensor (m); max_range when nothing is seen.
float64[] range
# Mounting angle per sensor (rad), robot frame (x forward, y left), CCW positive.
float64[] angle
# Shortest distance the sensors can report (m).
float64 min_range
# Longest distance the sensors can report (m).
float64 max_range
# Trial this reading belongs to (the trial manager's id from /trial/current; 0 = outside any trial).
# An LD node refuses (and counts) readings of any trial but the current one.
uint32 trial

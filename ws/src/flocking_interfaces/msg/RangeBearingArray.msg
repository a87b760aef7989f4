# Emulated range/bearing sensing of one robot for one sensory cycle: the neighbours it senses
# (at most N nearest within range M; failed robots are sensed too). range[i] and bearing[i]
# describe the same neighbour; both arrays have the same length (0 when none is sensed).
# header.stamp: time of the sensory cycle; header.frame_id: the robot's base frame.
std_msgs/Header header

# Distance to each neighbour (m).
float64[] range
# Bearing of each neighbour (rad), robot frame (x forward, y left), CCW positive, in (-pi, pi].
float64[] bearing
# Sensory cycle index since the start of the current trial (count; 0 = the trial's first cycle).
uint32 cycle
# The same bearings as unit vectors (x forward, y left), in the same order; empty when the source
# measures angles only. When present an LD node uses them as they are: converting to angles and
# back changes the last bits, which the flock's dynamics amplify, so a lockstep graph carries them
# to stay bit-identical to the batch engine.
float64[] bearing_x
float64[] bearing_y
# Trial this reading belongs to (the trial manager's id from /trial/current; 0 = outside any trial).
# An LD node refuses (and counts) readings of any trial but the current one.
uint32 trial

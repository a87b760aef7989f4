# Lockstep tick, trial manager -> simulator: the task rules for the cycle starting at header.stamp
# have been applied; the simulator may sense and publish that cycle.
# header.stamp: simulated time of the cycle's start (equal to the stamp of the SimCycle it answers,
# or of the Reposition response's poses for cycle 0).
std_msgs/Header header

# Index of the cycle to run (count since the trial's reset).
uint32 cycle
# Robots that fail at the start of this cycle (random or injected), robot_id order.
uint32[] failed
# True when the trial is over: the simulator stops stepping and waits for the next Reposition.
bool stop
# Trial of this go (the trial manager's id from /trial/current; 0 = outside any trial).
uint32 trial

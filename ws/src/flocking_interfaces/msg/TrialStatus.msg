# Periodic status of the running trial, published by the trial manager.
std_msgs/Header header

# Simulated time since trial start (s).
float64 sim_time
# Number of robots that have entered the goal area B.
uint32 robots_in_goal
# Number of robots that have failed so far.
uint32 failures
# Number of robots still working (not failed).
uint32 working
# True while a trial is in progress.
bool running

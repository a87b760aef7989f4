# What happened to one robot during a trial.

# Robot index in the trial (0-based).
uint32 robot_id
# True if the robot failed (stopped) during the trial.
bool failed
# Simulated time of the failure since trial start (s); -1 if it never failed.
float64 failure_time
# Why it failed: random, injected, watchdog (the simulator's), lost (by the pose source); "" if it never failed.
string failure_cause
# True if the robot entered the goal area B.
bool reached_goal
# Simulated time at which it first entered B (s); -1 if never.
float64 goal_time
# Distance travelled over the whole trial (m).
float64 path_length
# Wheel commands the simulator clipped to the robot model's limits during the trial (count).
uint32 clamped_commands
# Wheel commands the simulator ignored because a speed was NaN or infinite (count).
uint32 rejected_commands

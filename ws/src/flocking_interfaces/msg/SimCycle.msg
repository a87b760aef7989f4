# Lockstep tick, simulator -> trial manager: the simulator finished one sensory cycle.
# header.stamp: simulated time after the cycle's motion (the start of the next cycle).
std_msgs/Header header

# Cycles completed since the trial's reset (count; the poses below are after cycle `cycle - 1`).
uint32 cycle
# Ground-truth poses after the motion, one per robot in robot_id order (world frame):
# x (m), y (m), heading (rad, CCW from +x).
float64[] x
float64[] y
float64[] heading
# Robots the watchdog stopped during this cycle (their commands did not arrive in time).
uint32[] stopped
# Wheel speeds (m/s) the simulator applied during this cycle, one per robot: the robot's last
# command after the actuator limits, zero for failed, stopped or silent robots.
float64[] left
float64[] right
# Per robot, since the trial started: commands clipped to the robot model's wheel limits, and
# commands ignored because a speed was NaN or infinite (flocking_core.ld.actuation.limit_wheels).
uint32[] clamped_commands
uint32[] rejected_commands
# Trial of this tick (the trial of the last go) (the trial manager's id from /trial/current; 0 = outside any trial).
uint32 trial

# A robot has failed: it stops where it is and stays visible to the other robots' sensors.
# header.stamp: time of the failure.
std_msgs/Header header

# Robot index in the trial (0-based).
uint32 robot_id
# Why it failed: "random" (failure process with rate theta), "injected" (service call),
# or "watchdog" (the robot stopped responding).
string cause

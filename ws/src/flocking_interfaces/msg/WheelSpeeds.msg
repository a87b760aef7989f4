# Wheel speed command (or measurement) of a differential-drive robot.
std_msgs/Header header

# Left wheel linear speed (m/s), positive forward.
float64 left
# Right wheel linear speed (m/s), positive forward.
float64 right

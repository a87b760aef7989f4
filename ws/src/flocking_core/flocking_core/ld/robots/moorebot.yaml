# Moorebot-like differential-drive disc. Lengths in m, speeds in m/s, angles in degrees
# (robot frame: x forward, y left, counter-clockwise positive).
name: moorebot
radius: 0.12
wheel_base: 0.20
max_wheel_speed: 0.30
mass: 1.5
ir:
  angles_deg: [60.0, 20.0, -20.0, -60.0]
  min_range: 0.10
  max_range: 0.80
  trigger_distance: 0.25
avoid_speed: 0.15
# true (default): an avoidance spin keeps its direction until the front is clear. false is the
# first avoidance law, which dithers in place when squarely facing a wall (docs/FIDELITY.md).
avoid_hold_spin: true
# How the base takes commands: wheels (flocking_interfaces/WheelSpeeds on cmd_wheels) or twist
# (geometry_msgs/Twist on cmd_vel, zero lateral speed), see flocking_core.ld.actuation.
base: wheels

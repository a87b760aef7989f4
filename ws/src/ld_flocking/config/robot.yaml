# One robot's settings for `flock robot --id K --config robot.yaml` (options on the command line win).
# Unknown keys are refused. Installed as share/ld_flocking/config/robot.yaml.

# Robot model: a shipped name (moorebot, moorebot_twist) or a robot YAML path. It gives the IR
# layout, the wheel limits every command is clamped to, and the default base.
robot_model: moorebot
# How the base takes commands: wheels (flocking_interfaces/WheelSpeeds on cmd_wheels) or twist
# (geometry_msgs/Twist on cmd_vel, zero lateral speed). Leave out for the robot model's.
base: wheels
# Stop the base when the freshest range_bearing is older than this (wall seconds). Also the QoS
# deadline requested from the sensing publishers, which must offer one no longer than this.
max_sensing_age: 0.3
# 0: act only when all four inputs of a cycle arrived (lockstep simulation). Over a lossy radio
# link: act at most this long (s) after a new range_bearing with the freshest other inputs.
companion_wait: 0.05
# LD parameters (paper Table I); missing ones keep their defaults. `--params ld.yaml` replaces them.
ld:
  V: 0.20
  N: 4
  C: 0.7
  M: 2.0
  K0: 0.05
  K1: 1.0
  K2: 0.5
  P: 1.0

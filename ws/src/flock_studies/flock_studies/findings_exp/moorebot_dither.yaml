# issue 14 variant: moorebot.yaml with the first avoidance law (no spin hold).
name: moorebot_dither
radius: 0.12
wheel_base: 0.2
max_wheel_speed: 0.3
mass: 1.5
ir:
  angles_deg:
  - 60.0
  - 20.0
  - -20.0
  - -60.0
  min_range: 0.1
  max_range: 0.8
  trigger_distance: 0.25
avoid_speed: 0.15
avoid_hold_spin: false
base: wheels

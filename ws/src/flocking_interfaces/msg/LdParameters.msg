# The 8 tunable parameters of the leaderless distributed (LD) flocking controller (paper Table I).

# V: desired forward speed (m/s).
float64 v
# N: maximum number of neighbours used (count; integral value, 0 = no interaction).
float64 n
# C: desired inter-agent distance, the "cushion" (m).
float64 c
# M: maximum neighbour sensor range (m).
float64 m
# K0: turning gain (m/s/rad).
float64 k0
# K1: weight of the CoM direction in the turn term (dimensionless).
float64 k1
# K2: forward-speed modulation gain (dimensionless).
float64 k2
# P: goal attraction (m).
float64 p

"""Lab support without ROS: driving the robots back to their start poses between trials.

``reposition.Repositioner`` plans collision-free, deadlock-free motions on a space-time grid
(``grid``, ``astar``, ``plan``) and follows them with a shared plan clock (``follow``).
"""

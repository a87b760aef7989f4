"""Everything a robot runs, and nothing of the simulator, the tracker or the trial manager.

The LD law (paper eqs. 2-7), its 8 parameters, one robot's controller update and the robot model.
"""

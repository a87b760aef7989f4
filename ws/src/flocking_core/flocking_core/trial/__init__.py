"""The flocking task: failures, the end condition, T, D, I and the cost, in one trial loop.

The loop's rules (``loop``) are shared by the batch engine, the stepped trial and the trial manager node.
"""

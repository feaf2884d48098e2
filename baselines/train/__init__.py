"""``cobot train``: SB3 PPO/SAC, imitation (behaviour cloning, DAgger, phase experts), Ray RLlib, and
the run records and checkpoints they share.
"""

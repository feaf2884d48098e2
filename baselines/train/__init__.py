"""``cobot train``: the typed config (``config``, whose fields generate the command line), SB3
PPO/SAC, imitation (behaviour cloning, DAgger, phase experts), Ray RLlib, and the run records
(one ``progress.csv`` schema for every backend) and checkpoints they share.
"""

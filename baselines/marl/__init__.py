"""Multi-robot RL on BenchMARL: the run's typed config (``config``, light: no torch), the batched
TorchRL env over the suite's tasks and the training run.
"""

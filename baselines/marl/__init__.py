"""Multi-robot RL on BenchMARL: the batched TorchRL env over the suite's tasks and the training run.
"""

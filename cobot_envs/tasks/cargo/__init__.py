"""The cargo tasks' shared parts: one load, the robots around it, and its scenes.

Modules, numpy side and compiled side:
    load_geometry: the load as the robots see and hold it: the detector's config, grasp
        faces, grasp errors, the detector's rows (``DETECTION_BLOCKS``), the carried-load
        rows (``CARRY_BLOCKS``) and the carrying formation.
    load_kernels: the compiled geometry of one load behind them.
    scenes: a floating load (approach, grasp) and a carried load (transport, placement):
        spawned by one function, observed through one layout and one compiled pass.
    observation_kernels: the compiled observations of the cargo tasks (unload's too).
    score_kernels: the compiled scores of approach and grasp.
"""

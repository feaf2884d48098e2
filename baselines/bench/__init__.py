"""Every benchmark of the suite: one module per ``cobot bench WHAT`` (figures, never unit tests).

Modules:
    command: The ``cobot bench`` sub-command (registered by :mod:`baselines.cli`).
    world: ``cobot bench world``, physics steps/s of ``ZeroGWorld`` next to the bare floor.
    drift: ``cobot bench drift``, momentum and energy drift of a torque-free tumble.
    control: ``cobot bench control``, controller cost per step and NMPC vs PD + SO(3).
    tracker: The pose tracker's per-step cost (part of ``cobot bench control``).
    nmpc: NMPC's per-step cost and tracking (part of ``cobot bench control``; also
        ``python -m baselines.bench.nmpc``).
    envs: ``cobot bench envs``, env-steps/s (sustained headline, best burst beside it)
        next to the bare-engine floor and the interface floor.
    estimate: ``cobot bench estimate``, wall times of the estimation pipeline.
    vision: ``cobot bench vision``, camera render and marker detection ms per frame, and
        env-steps/s with cameras and the marker detector on vs off.
    train: ``cobot bench train``, env steps/s during PPO per task and backend.
    profile: ``cobot bench profile``, the time split of a MAPPO iteration.
    batched: ``cobot bench batched``, the batched env's env-steps/s next to the single env's.
    physics_rate: ``cobot bench physics-rate``, a training physics rate's error against 240 Hz.

The bare-engine floor loop itself calls pybullet, so it lives in
:mod:`cobot_envs.world.bench_floor` (only ``cobot_envs.world`` imports pybullet).
"""

from baselines.bench.command import add_parser, run

__all__ = ["add_parser", "run"]

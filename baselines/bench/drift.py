"""``cobot bench drift``: momentum and energy drift of a torque-free tumble.

Relative drift of the inertial angular momentum and the kinetic energy of a free
box with three distinct moments over 20 s, versus the physics rate and the body
rate, with pybullet's own step and with ``WorldConfig(exact_free_flight=True)``.
"""

from __future__ import annotations

import numpy as np


def drift_study(rates: tuple[float, ...] = (0.2, 1.2), hzs: tuple[int, ...] = (240, 480, 960, 1920),
                duration: float = 20.0) -> list[dict[str, float]]:
    """Relative drift of inertial angular momentum and kinetic energy of a free tumble."""
    from cobot_envs.loads import LoadSpec
    from cobot_envs.world.sim import WorldConfig, ZeroGWorld

    inertia = ((0.10, 0.0, 0.0), (0.0, 0.2, 0.0), (0.0, 0.0, 0.27))
    spec = LoadSpec(size=(0.3, 0.3, 0.3), mass=5.0, inertia=inertia)
    j = np.array(inertia)
    out = []
    for rate in rates:
        omega0 = rate * np.array([0.6, 0.3, -0.74]) / np.linalg.norm([0.6, 0.3, -0.74])
        for hz, exact in [(h, False) for h in hzs] + [(240, True)]:
            cfg = WorldConfig(physics_hz=hz, with_station=False, exact_free_flight=exact)
            with ZeroGWorld(cfg) as world:
                lid = world.add_load(spec, [0, 0, 0], angular_velocity_body=omega0)

                def invariants(lid: int = lid) -> tuple[np.ndarray, float]:
                    st = world.load_state(lid)
                    w = st.angular_velocity
                    return st.rotation @ (j @ w), 0.5 * float(w @ j @ w)

                h0, e0 = invariants()
                dh, de = 0.0, 0.0
                for _ in range(int(duration)):
                    world.step(hz)
                    h, e = invariants()
                    dh = max(dh, float(np.linalg.norm(h - h0) / np.linalg.norm(h0)))
                    de = max(de, abs(e - e0) / e0)
            out.append({"rate_rad_s": rate, "physics_hz": hz, "exact_free_flight": exact,
                        "momentum_drift": dh,
                        "energy_drift": de})
    return out

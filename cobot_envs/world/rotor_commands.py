"""Rotor commands held on each robot and the body wrenches they apply.

Each robot holds rotor commands ``u``; at every physics substep the world turns
them into the body wrench ``A @ u`` (the model's actuation matrix) and applies it
at the CoM, because pybullet clears external forces after each
``stepSimulation``. The wrench is handed to pybullet in the body's own frame
(``LINK_FRAME``), so pybullet rotates it by the current attitude inside the step,
with no state read per substep; this equals rotating it in Python and applying it
in ``WORLD_FRAME`` up to round-off (a few 1e-16 per substep,
``tests/world/test_fast_paths.py``). With ``exact_free_flight`` the world-frame
wrench is needed for the RK4 step anyway, so that mode applies it in
``WORLD_FRAME``. Optional first-order rotor lag and actuator noise come from the
:class:`~cobot_envs.robots.cobot.CobotModel`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pybullet as pb

from cobot_envs.geometry.linalg import matmul
from cobot_envs.robots.rotor_kernels import clip_rows, held_wrenches, rotor_wrenches
from cobot_envs.world.bodies import Body


class WorldActuation:
    """Rotor commands and wrenches of a :class:`~cobot_envs.world.sim.ZeroGWorld`'s robots.

    Reads and writes the world's fields (set by ``ZeroGWorld._start``).
    """

    dt: float
    rng: np.random.Generator
    _robots: list[Body]
    _command_plans: dict[tuple[int, ...], Any]
    _substep_plan: list[tuple[int, list[float], list[float]]] | None
    _get: Any

    def set_rotor_commands(self, wid: int, u: Any) -> None:
        """Hold rotor commands ``u`` (6 values in [-1, 1]) on robot ``wid`` until changed."""
        body = self._get(wid, "robot")
        try:
            arr = np.asarray(u, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"robot {wid} rotor commands must be 6 numbers, got {u!r}") from None
        if arr.shape != (6,):
            raise ValueError(f"robot {wid} rotor commands must have shape (6,), got {arr.shape}")
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"robot {wid} rotor command u[{i}] is not finite ({arr[i]})")
        over = np.abs(arr) > 1.0 + 1e-9
        if over.any():
            i = int(np.argmax(over))
            raise ValueError(f"robot {wid} rotor command u[{i}]={arr[i]} is outside [-1, 1]")
        self._hold(body, np.clip(arr, -1.0, 1.0))

    def set_rotor_commands_many(self, wids: Sequence[int], u: Any) -> None:
        """:meth:`set_rotor_commands` of several robots: row ``i`` of ``u`` (n, 6) on robot
        ``wids[i]`` (one compiled validation for the whole array; errors name the robot).
        Robots whose wrench is steady get it computed here, all in one kernel call
        (:func:`set_rotor_commands_worlds` of this world alone)."""
        set_rotor_commands_worlds([self], [wids], u)

    def _command_plan(self, wids: Sequence[int]) -> tuple[list[Body], bool, bool, Any, bytes]:
        """The cached plan of commands for ``wids``: their bodies, whether their wrenches
        batch (one model, steady, body axes principal), whether they are every robot of the
        world in order, their model's actuation matrix and its bytes (equal matrices of
        other worlds' models batch with it)."""
        key = tuple(wids)
        plan = self._command_plans.get(key)
        if plan is None:
            bodies = [self._get(w, "robot") for w in wids]
            models = {id(b.model) for b in bodies}
            batch = len(models) == 1 and all(b.steady and b.inertial_rot_t is None
                                             for b in bodies)
            # every robot of the world, in its order: the substep plan can be kept as is
            whole = [id(b) for b in bodies] == [id(b) for b in self._robots]
            matrix = bodies[0].model.actuation_matrix if bodies else None  # type: ignore[union-attr]
            plan = self._command_plans[key] = (bodies, batch, whole, matrix,
                                               b"" if matrix is None else matrix.tobytes())
        return plan

    def _hold(self, body: Body, u: np.ndarray) -> None:
        body.u_cmd = u
        body.wrench = None
        body.local = None
        self._substep_plan = None

    def rotor_commands(self, wid: int) -> np.ndarray:
        """The effective rotor commands of robot ``wid`` (after lag) at the last substep."""
        body = self._get(wid, "robot")
        assert body.u_act is not None
        return body.u_act.copy()

    def _effective_u(self, body: Body) -> np.ndarray:
        model = body.model
        assert model is not None and body.u_cmd is not None and body.u_act is not None
        if model.rotor_time_constant > 0:
            alpha = 1.0 - math.exp(-self.dt / model.rotor_time_constant)
            body.u_act = body.u_act + alpha * (body.u_cmd - body.u_act)
        else:
            body.u_act = body.u_cmd
        u = body.u_act
        if model.actuator_noise_std > 0:
            u = np.clip(u + self.rng.normal(0.0, model.actuator_noise_std, 6), -1.0, 1.0)
        return u

    def _body_wrenches(self, robots: list[Body]) -> list[tuple[int, list[float], list[float]]]:
        """(uid, force, torque) of every robot in its own inertial frame, for pybullet's
        ``LINK_FRAME`` (pybullet rotates them by the current attitude)."""
        return [(body.uid, *self._local_wrench(body)) for body in robots]

    def _apply_world_wrenches(self, cid: int, robots: list[Body]
                              ) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Apply every robot's wrench rotated to the world frame; uid -> (force, torque)."""
        applied: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for body in robots:
            wrench = self._wrench(body)
            pos, orn = pb.getBasePositionAndOrientation(body.uid, physicsClientId=cid)
            rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
            if body.inertial_rot_t is not None:  # principal axes differ from body axes
                rot = matmul(rot, body.inertial_rot_t)
            fw = matmul(rot, wrench)
            pb.applyExternalForce(body.uid, -1, fw[:, 0].tolist(), pos, pb.WORLD_FRAME,
                                  physicsClientId=cid)
            pb.applyExternalTorque(body.uid, -1, fw[:, 1].tolist(), pb.WORLD_FRAME,
                                   physicsClientId=cid)
            applied[body.uid] = (fw[:, 0], fw[:, 1])
        return applied

    def _wrench(self, body: Body) -> np.ndarray:
        """Body force and torque as the columns of a 3x2 array (cached when constant)."""
        model = body.model
        assert model is not None
        if body.wrench is not None and body.steady:
            return body.wrench
        row = np.empty((1, 6))
        rotor_wrenches(model.actuation_matrix, self._effective_u(body)[None, :], row)
        wrench = row.reshape(2, 3).T
        body.wrench = wrench
        return wrench

    def _local_wrench(self, body: Body) -> tuple[list[float], list[float]]:
        """Force and torque in pybullet's inertial frame of the body, as lists (cached
        when constant)."""
        if body.local is not None and body.steady:
            return body.local
        wrench = self._wrench(body)
        if body.inertial_rot_t is not None:  # principal axes differ from body axes
            wrench = matmul(body.inertial_rot_t, wrench)
        body.local = (wrench[:, 0].tolist(), wrench[:, 1].tolist())
        return body.local


def set_rotor_commands_worlds(worlds: Sequence[WorldActuation], wids: Sequence[Sequence[int]],
                              u: Any) -> None:
    """:meth:`WorldActuation.set_rotor_commands_many` of several worlds at once: the rows of
    ``u`` (stacked world after world) on robots ``wids[k]`` of ``worlds[k]``, one compiled
    validation (and, where every robot's wrench batches with one actuation matrix, one
    wrench kernel) for all of them; errors name the world (with several) and the robot."""
    plans = [world._command_plan(ids) for world, ids in zip(worlds, wids, strict=True)]
    arr = np.asarray(u, dtype=float)
    m = sum(len(plan[0]) for plan in plans)
    if arr.shape != (m, 6):
        raise ValueError(f"rotor commands of robots {[list(ids) for ids in wids]} must have "
                         f"shape ({m}, 6), got {arr.shape}")
    matrix, same = plans[0][3], plans[0][4]
    batch = all(plan[1] and plan[4] == same for plan in plans)
    clipped, wrench = np.empty((m, 6)), np.empty((m, 6))
    if batch:
        bad = held_wrenches(matrix, arr, 1.0 + 1e-9, clipped, wrench)
    else:
        bad = clip_rows(arr, 1.0 + 1e-9, clipped)
    if bad >= 0:  # raises naming the robot and saying what is wrong
        row = bad
        for k, (world, ids) in enumerate(zip(worlds, wids, strict=True)):
            if row < len(ids):
                try:
                    world.set_rotor_commands(ids[row], arr[bad])
                except ValueError as exc:
                    raise ValueError(f"world {k}: {exc}" if len(worlds) > 1 else str(exc)) from None
            row -= len(ids)
    rows = wrench.tolist() if batch else None
    start = 0
    for world, (bodies, _, whole, _, _) in zip(worlds, plans, strict=True):
        end = start + len(bodies)
        if rows is None:
            for body, row in zip(bodies, clipped[start:end], strict=True):
                world._hold(body, row)
            start = end
            continue
        plan = []
        for body, row, w in zip(bodies, clipped[start:end], rows[start:end], strict=True):
            body.u_cmd = body.u_act = row  # steady: no lag, no actuator noise
            body.wrench = None
            force, torque = w[:3], w[3:]
            body.local = (force, torque)
            plan.append((body.uid, force, torque))
        # what step() would build from the bodies, built once here
        world._substep_plan = plan if whole else None
        start = end

"""Contacts and attachments: contact impulses folded per body pair, attach, dock, detach."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as pb

from cobot_envs.geometry import compose, invert
from cobot_envs.geometry.linalg import matvec, vec_norm
from cobot_envs.validation import check_vector
from cobot_envs.world.bodies import IDENTITY_Q, Body

#: Body kinds in the order a contact's kind names them ('robot-wall', 'load-wall', ...).
KIND_ORDER = {"robot": 0, "load": 1, "wall": 2}


@dataclass(frozen=True)
class Contact:
    """Contact between two bodies accumulated over the last :meth:`ZeroGWorld.step`.

    Attributes:
        kind: 'robot-wall', 'robot-robot', 'robot-load', 'load-wall' or 'load-load'.
        a, b: World body ids (robot / load ids as returned by ``add_*``; -1 for walls).
        impulse: Normal impulse summed over the substeps (N s).
        peak_force: Largest normal force in one substep (N).
    """

    kind: str
    a: int
    b: int
    impulse: float
    peak_force: float


class WorldContacts:
    """Contacts and attachments of a :class:`~cobot_envs.world.sim.ZeroGWorld`.

    Reads and writes the world's fields (set by ``ZeroGWorld._start``).
    """

    client: int
    config: Any
    dt: float
    _bodies: dict[int, Body]
    _by_uid: dict[int, int]
    _constraints: dict[int, tuple[int, int]]
    _contacts: dict[tuple[int, int], list[float]]
    _get: Any
    body_state: Any

    def _accumulate_contacts(self, cid: int) -> set[int]:
        """Accumulate this substep's contacts; returns the pybullet uids in contact."""
        points = pb.getContactPoints(physicsClientId=cid)
        self._fold_contacts(points)
        touching: set[int] = set()
        for pt in points:
            touching.add(pt[1])
            touching.add(pt[2])
        return touching

    def _fold_contacts(self, points: Sequence[Any]) -> None:
        """Add one substep's contact points to the per-pair impulse and peak force."""
        by_uid, acc_all, dt = self._by_uid, self._contacts, self.dt
        for pt in points:
            a, b, force = by_uid.get(pt[1], -1), by_uid.get(pt[2], -1), pt[9]
            key = (a, b) if a <= b else (b, a)
            acc = acc_all.get(key)
            if acc is None:
                acc = acc_all[key] = [0.0, 0.0]
            acc[0] += force * dt
            if force > acc[1]:
                acc[1] = force

    def contacts(self) -> list[Contact]:
        """Contacts accumulated over the last :meth:`step`, one entry per body pair."""
        if not self._contacts:
            return []
        order = KIND_ORDER
        out = []
        for (a, b), (impulse, peak) in sorted(self._contacts.items()):
            if a not in self._bodies or b not in self._bodies:
                continue
            ba, bb = self._bodies[a], self._bodies[b]
            if order[ba.kind] > order[bb.kind]:
                a, b, ba, bb = b, a, bb, ba
            out.append(Contact(f"{ba.kind}-{bb.kind}", a if ba.kind != "wall" else -1,
                               b if bb.kind != "wall" else -1, impulse, peak))
        return out

    def _relative_fixed(self, parent: Body, child: Body) -> int:
        cid = self.client
        p_pos, p_orn = pb.getBasePositionAndOrientation(parent.uid, physicsClientId=cid)
        c_pos, c_orn = pb.getBasePositionAndOrientation(child.uid, physicsClientId=cid)
        inv_pos, inv_orn = invert(np.asarray(p_pos), np.asarray(p_orn))
        rel_pos, rel_orn = compose(inv_pos, inv_orn, np.asarray(c_pos), np.asarray(c_orn))
        cons = pb.createConstraint(parent.uid, -1, child.uid, -1, pb.JOINT_FIXED, [0, 0, 0],
                                   rel_pos.tolist(), [0, 0, 0], rel_orn.tolist(), IDENTITY_Q,
                                   physicsClientId=cid)
        pb.changeConstraint(cons, maxForce=self.config.constraint_max_force, physicsClientId=cid)
        pb.setCollisionFilterPair(parent.uid, child.uid, -1, -1, 0, physicsClientId=cid)
        return cons

    def _point_world(self, wid: int, point: Any) -> np.ndarray:
        st = self.body_state(wid)
        return st.position + matvec(st.rotation, check_vector(f"body {wid} attach point", point, 3))

    def attach(self, robot: int, load: int, robot_point: Any = None, load_point: Any = (0, 0, 0),
               max_gap: float = 0.05) -> int:
        """Rigidly attach ``load`` to ``robot`` at their current relative pose.

        Args:
            robot: Robot id.
            load: Load id.
            robot_point: Gripper point on the robot (body frame); default the model's.
            load_point: Grasp point on the load (box frame).
            max_gap: Largest allowed distance (m) between the two points.

        Returns:
            The attachment id, for :meth:`detach`.
        """
        rb, lb = self._get(robot, "robot"), self._get(load, "load")
        rp = rb.model.gripper_point if robot_point is None else robot_point  # type: ignore[union-attr]
        gap = vec_norm(self._point_world(robot, rp) - self._point_world(load, load_point))
        if gap > max_gap:
            raise ValueError(f"robot {robot} gripper is {gap:.3f} m from load {load}'s grasp point "
                             f"(max_gap {max_gap} m): move closer before attaching")
        cons = self._relative_fixed(rb, lb)
        self._constraints[cons] = (robot, load)
        return cons

    def dock(self, robot_a: int, robot_b: int, port_a: int = 0, port_b: int = 1,
             max_gap: float = 0.05) -> int:
        """Dock two robots by their docking ports (fixed constraint); returns its id."""
        ra, rb = self._get(robot_a, "robot"), self._get(robot_b, "robot")
        pa = ra.model.docking_ports[port_a]  # type: ignore[union-attr]
        pbp = rb.model.docking_ports[port_b]  # type: ignore[union-attr]
        gap = vec_norm(self._point_world(robot_a, pa) - self._point_world(robot_b, pbp))
        if gap > max_gap:
            raise ValueError(f"robots {robot_a} and {robot_b} docking ports are {gap:.3f} m apart "
                             f"(max_gap {max_gap} m)")
        cons = self._relative_fixed(ra, rb)
        self._constraints[cons] = (robot_a, robot_b)
        return cons

    def detach(self, attachment: int) -> None:
        """Remove an attachment or docking made by :meth:`attach` / :meth:`dock`."""
        if attachment not in self._constraints:
            raise ValueError(f"unknown attachment {attachment}; active: {sorted(self._constraints)}")
        a, b = self._constraints.pop(attachment)
        cid = self.client
        pb.removeConstraint(attachment, physicsClientId=cid)
        pb.setCollisionFilterPair(self._bodies[a].uid, self._bodies[b].uid, -1, -1, 1,
                                  physicsClientId=cid)

    @property
    def attachments(self) -> dict[int, tuple[int, int]]:
        """Active attachments: id -> (parent, child) world ids."""
        return dict(self._constraints)

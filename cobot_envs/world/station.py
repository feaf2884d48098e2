"""Station module and docked logistics module geometry (pure data, no pybullet).

Frame: X along the module axis, the station module spans ``x in [0, 8]`` with a
2 m x 2 m free cross-section (``y, z in [-1, 1]``), rack faces on its four
walls. At ``x = 8`` a bulkhead with a hatch (0.8 m wide in Y, 1.1 m tall in Z)
opens into a logistics module (``x in [8, 12]``, same cross-section) whose
racks hold cargo slots on its side walls. The pickup area is the logistics
module; storage slots are on the station module's side racks.

Walls are boxes with an inner face exactly on the free-space boundary, so
clearances are simple signed distances, computed here without the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cobot_envs.geometry.linalg import vec_norm
from cobot_envs.validation import check_positive


@dataclass(frozen=True)
class Box:
    """A static axis-aligned box: centre and half extents in metres."""

    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    name: str


@dataclass(frozen=True)
class Slot:
    """A cargo slot: pose of the bag's centre when stowed, and which rack holds it."""

    name: str
    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    module: str


@dataclass(frozen=True)
class StationConfig:
    """Dimensions of the station interior.

    Attributes:
        module_length: Length of the station module along X (m).
        half_width: Half of the free cross-section in Y and Z (m).
        hatch_width: Hatch opening along Y (m).
        hatch_height: Hatch opening along Z (m).
        logistics_length: Length of the logistics module (m).
        wall_thickness: Thickness of wall boxes (m).
    """

    module_length: float = 8.0
    half_width: float = 1.0
    hatch_width: float = 0.8
    hatch_height: float = 1.1
    logistics_length: float = 4.0
    wall_thickness: float = 0.1

    def __post_init__(self) -> None:
        for name in ("module_length", "half_width", "hatch_width", "hatch_height",
                     "logistics_length", "wall_thickness"):
            check_positive(f"StationConfig.{name}", getattr(self, name))
        if self.hatch_width >= 2 * self.half_width or self.hatch_height >= 2 * self.half_width:
            raise ValueError("StationConfig.hatch_width/hatch_height must be smaller than the "
                             f"cross-section {2 * self.half_width} m")

    @property
    def hatch_x(self) -> float:
        """X of the bulkhead holding the hatch."""
        return self.module_length

    @property
    def length(self) -> float:
        """Total interior length (station + logistics module)."""
        return self.module_length + self.logistics_length


class Station:
    """The interior geometry: wall boxes, hatch, slots and clearance queries."""

    def __init__(self, config: StationConfig | None = None) -> None:
        self.config = config or StationConfig()
        self.boxes: tuple[Box, ...] = tuple(self._make_boxes())
        self.slots: tuple[Slot, ...] = tuple(self._make_slots())

    def _make_boxes(self) -> list[Box]:
        c = self.config
        t, hw, length = c.wall_thickness, c.half_width, c.length
        mid = length / 2.0
        half_len = length / 2.0 + t
        boxes = [
            Box((mid, hw + t / 2, 0.0), (half_len, t / 2, hw + t), "rack_port"),
            Box((mid, -hw - t / 2, 0.0), (half_len, t / 2, hw + t), "rack_starboard"),
            Box((mid, 0.0, hw + t / 2), (half_len, hw, t / 2), "rack_overhead"),
            Box((mid, 0.0, -hw - t / 2), (half_len, hw, t / 2), "rack_deck"),
            Box((-t / 2, 0.0, 0.0), (t / 2, hw, hw), "endcap_aft"),
            Box((length + t / 2, 0.0, 0.0), (t / 2, hw, hw), "endcap_logistics"),
        ]
        # Bulkhead at hatch_x with a rectangular opening, made of four boxes.
        x, ww, hh = c.hatch_x, c.hatch_width / 2, c.hatch_height / 2
        side = (hw - ww) / 2
        vert = (hw - hh) / 2
        boxes += [
            Box((x, ww + side, 0.0), (t / 2, side, hw), "bulkhead_port"),
            Box((x, -ww - side, 0.0), (t / 2, side, hw), "bulkhead_starboard"),
            Box((x, 0.0, hh + vert), (t / 2, ww, vert), "bulkhead_top"),
            Box((x, 0.0, -hh - vert), (t / 2, ww, vert), "bulkhead_bottom"),
        ]
        return boxes

    def _make_slots(self) -> list[Slot]:
        """Cargo slots: 3 per side rack in the logistics module, 6 per side in the station."""
        c = self.config
        slots = []
        depth = 0.3  # a stowed bag's centre sits this far from the rack face
        for module, x0, x1, count in (("logistics", c.hatch_x, c.length, 3),
                                      ("station", 0.0, c.hatch_x, 6)):
            xs = np.linspace(x0, x1, count + 2)[1:-1]
            for side, sign in (("port", 1.0), ("starboard", -1.0)):
                for k, x in enumerate(xs):
                    pos = (float(x), sign * (c.half_width - depth), 0.0)
                    slots.append(Slot(f"{module}_{side}_{k}", pos, (0.0, 0.0, 0.0, 1.0), module))
        return slots

    def slots_in(self, module: str) -> list[Slot]:
        """Slots of one module ('logistics' or 'station')."""
        return [s for s in self.slots if s.module == module]

    def wall_clearance(self, point: np.ndarray) -> float:
        """Signed distance (m) from ``point`` to the nearest wall box surface (< 0 inside one)."""
        p = np.asarray(point, dtype=float)
        best = np.inf
        for box in self.boxes:
            q = np.abs(p - np.asarray(box.center)) - np.asarray(box.half_extents)
            outside = vec_norm(np.maximum(q, 0.0))
            inside = min(float(np.max(q)), 0.0)
            best = min(best, outside + inside)
        return float(best)

    def contains(self, point: np.ndarray, clearance: float = 0.0) -> bool:
        """True if ``point`` is in free space with at least ``clearance`` to every wall."""
        c = self.config
        p = np.asarray(point, dtype=float)
        if not (0.0 <= p[0] <= c.length and abs(p[1]) <= c.half_width and abs(p[2]) <= c.half_width):
            return False
        return self.wall_clearance(p) >= clearance

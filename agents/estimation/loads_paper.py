"""Load distributions for the estimation study (paper section 6 and a physical one).

Paper distribution
------------------
The paper draws the *combined* (robot + load) parameters: mass N(8.8, 2) kg,
CoM offset N(0, 0.08) m per axis, inertia diagonal N(0.15, 0.05) kg m^2 and
"off-diagonal values" N(0.06, 0.01) kg m^2. Taken as tensor entries of +0.06,
even the mean tensor breaks the triangle inequality and nearly every draw is
unphysical; we read the 0.06 as *products of inertia*, i.e. tensor entries
``-0.06`` (``off_diagonal="products"``, the default), and redraw until the
tensor ``J_s`` (about the combined CoM) is positive definite and
triangle-consistent; the sampler records its acceptance rate (both readings'
shares: docs/estimation.md#load-distributions).

CTB-like distribution
---------------------
A Cargo Transfer Bag of random packing (a thin fabric shell plus a few solid
cuboid items of random size, position and mass) held at the gripper of a
:class:`~cobot_envs.robots.cobot.CobotModel` with its face on the gripper
point; the robot and box mass properties are combined about the combined CoM.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.estimation.params import InertialParams, consistency_issues, parallel_axis
from cobot_envs.loads import CTB_PRESETS
from cobot_envs.robots.cobot import CobotModel

#: Cargo Transfer Bag sizes (m) and nominal full masses (kg), keyed "0.5", "1.0", "2.0";
#: the same table as :data:`cobot_envs.loads.CTB_PRESETS`, not a copy
#: (docs/architecture.md#physical-defaults-and-their-sources).
CTB_TYPES: dict[str, tuple[tuple[float, float, float], float]] = {
    kind.removeprefix("ctb_"): spec for kind, spec in CTB_PRESETS.items()}


@dataclass(frozen=True)
class PaperLoadDistribution:
    """The paper's distribution of combined inertial parameters.

    Attributes:
        mass_mean, mass_std: Combined mass (kg).
        offset_std: CoM offset std per axis (m), mean zero.
        diagonal_mean, diagonal_std: Inertia diagonal (kg m^2).
        off_diagonal_mean, off_diagonal_std: Off-diagonal values (kg m^2).
        off_diagonal: ``"products"`` (tensor entries are minus the draws) or
            ``"entries"`` (tensor entries are the draws, as printed).
        max_tries: Proposal limit per accepted draw.
    """

    mass_mean: float = 8.8
    mass_std: float = 2.0
    offset_std: float = 0.08
    diagonal_mean: float = 0.15
    diagonal_std: float = 0.05
    off_diagonal_mean: float = 0.06
    off_diagonal_std: float = 0.01
    off_diagonal: str = "products"
    max_tries: int = 100_000

    def __post_init__(self) -> None:
        if self.off_diagonal not in ("products", "entries"):
            raise ValueError(f"PaperLoadDistribution.off_diagonal must be 'products' or "
                             f"'entries', got {self.off_diagonal!r}")


class PaperLoadSampler:
    """Rejection sampler of :class:`PaperLoadDistribution`, counting proposals.

    Args:
        distribution: The distribution.
        rng: Random generator.
    """

    def __init__(self, distribution: PaperLoadDistribution | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.distribution = distribution or PaperLoadDistribution()
        self.rng = rng if rng is not None else np.random.default_rng()
        self.proposals = 0
        self.accepted = 0

    @property
    def acceptance_rate(self) -> float:
        """Accepted / proposed so far (nan before the first proposal)."""
        return self.accepted / self.proposals if self.proposals else float("nan")

    def propose(self) -> InertialParams:
        """One raw draw (may be unphysical)."""
        d, r = self.distribution, self.rng
        self.proposals += 1
        mass = r.normal(d.mass_mean, d.mass_std)
        offset = r.normal(0.0, d.offset_std, 3)
        diag = r.normal(d.diagonal_mean, d.diagonal_std, 3)
        off = r.normal(d.off_diagonal_mean, d.off_diagonal_std, 3)
        sign = -1.0 if d.off_diagonal == "products" else 1.0
        j = np.diag(diag)
        j[0, 1] = j[1, 0] = sign * off[0]
        j[0, 2] = j[2, 0] = sign * off[1]
        j[1, 2] = j[2, 1] = sign * off[2]
        return InertialParams(mass=mass, com_offset=offset, inertia_com=j)

    def sample(self) -> InertialParams:
        """Redraw until ``m > 0`` and J_s is positive definite and triangle-consistent."""
        for _ in range(self.distribution.max_tries):
            p = self.propose()
            if not consistency_issues(p.mass, p.inertia_com):
                self.accepted += 1
                return p
        raise RuntimeError(f"no physical draw in {self.distribution.max_tries} proposals")


def sample_paper_loads(
    count: int, rng: np.random.Generator, distribution: PaperLoadDistribution | None = None
) -> tuple[list[InertialParams], float]:
    """``count`` physical draws of the paper distribution and the acceptance rate."""
    sampler = PaperLoadSampler(distribution, rng)
    loads = [sampler.sample() for _ in range(count)]
    return loads, sampler.acceptance_rate


@dataclass(frozen=True)
class BoxLoad:
    """A packed box held at the gripper (field names match ``cobot_envs.loads.LoadSpec``).

    Attributes:
        size: Box extents along the robot body axes when held (m).
        mass: Box mass (kg).
        com_offset: Box CoM relative to its geometric centre, box frame (m).
        inertia: Box inertia about its CoM, box frame (3x3, kg m^2).
        centre_in_body: Geometric centre in the robot body frame (m).
        load_point: Point of the box (box frame) that touches the gripper.
    """

    size: tuple[float, float, float]
    mass: float
    com_offset: np.ndarray
    inertia: np.ndarray
    centre_in_body: np.ndarray
    load_point: np.ndarray


def _cuboid_inertia(mass: float, dims: np.ndarray) -> np.ndarray:
    a, b, c = dims
    return mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def sample_ctb_box(
    model: CobotModel,
    rng: np.random.Generator,
    *,
    ctb_type: str = "0.5",
    shell_fraction: float = 0.1,
    fill_range: tuple[float, float] = (0.3, 1.0),
    items_range: tuple[int, int] = (2, 8),
    total_mass: float | None = None,
) -> BoxLoad:
    """A CTB-like box of random packing, held with a face on the gripper point.

    The box axes are aligned with the body axes up to a random permutation of
    its dimensions; its face centre touches ``model.gripper_point`` and it
    extends along ``model.gripper_axis``.

    Args:
        model: The robot holding the box.
        rng: Random generator.
        ctb_type: Key of :data:`CTB_TYPES`.
        shell_fraction: Shell (fabric) mass as a fraction of the nominal mass.
        fill_range: Content mass fraction range of the nominal mass minus shell.
        items_range: Inclusive range of the number of items.
        total_mass: Box mass (kg) instead of a random fill of the nominal mass
            (shell ``shell_fraction * total_mass``, the rest in the items); the
            random stream is the same either way.

    Returns:
        :class:`BoxLoad`.
    """
    if ctb_type not in CTB_TYPES:
        raise ValueError(f"ctb_type must be one of {sorted(CTB_TYPES)}, got {ctb_type!r}")
    dims0, nominal = CTB_TYPES[ctb_type]
    dims = np.asarray(dims0)[rng.permutation(3)]
    shell = shell_fraction * nominal
    content = rng.uniform(*fill_range) * (nominal - shell)
    if total_mass is not None:
        if not np.isfinite(total_mass) or total_mass <= 0:
            raise ValueError(f"total_mass must be a positive number, got {total_mass}")
        shell = shell_fraction * total_mass
        content = total_mass - shell
    k = int(rng.integers(items_range[0], items_range[1] + 1))
    masses = rng.dirichlet(np.ones(k)) * content
    # Thin-walled box shell: mass spread over faces, about its centre.
    a, b, c = dims
    area = 2 * (a * b + b * c + a * c)
    jshell = np.zeros((3, 3))
    for ax in range(3):
        u, v = [i for i in range(3) if i != ax]
        face_m = shell * dims[u] * dims[v] / area  # each of the two faces normal to ax
        face = _cuboid_inertia(face_m, np.where(np.arange(3) == ax, 0.0, dims))
        offset = np.zeros(3)
        offset[ax] = dims[ax] / 2
        jshell += 2 * parallel_axis(face, face_m, offset)
    parts_m, parts_c, parts_j = [shell], [np.zeros(3)], [jshell]
    for mi in masses:
        size = dims * rng.uniform(0.2, 0.6, 3)
        centre = rng.uniform(-(dims - size) / 2, (dims - size) / 2)
        parts_m.append(mi)
        parts_c.append(centre)
        parts_j.append(_cuboid_inertia(mi, size))
    m = float(sum(parts_m))
    com = sum(mi * ci for mi, ci in zip(parts_m, parts_c, strict=True)) / m
    inertia = sum(parallel_axis(ji, mi, ci - com)
                  for mi, ci, ji in zip(parts_m, parts_c, parts_j, strict=True))
    axis = np.asarray(model.gripper_axis, float)
    half = float(np.abs(axis) @ dims) / 2
    centre_body = np.asarray(model.gripper_point, float) + axis * half
    return BoxLoad(size=(float(dims[0]), float(dims[1]), float(dims[2])), mass=m,
                   com_offset=np.asarray(com), inertia=np.asarray(inertia),
                   centre_in_body=centre_body, load_point=-axis * half)


def combine_robot_and_box(model: CobotModel, box: BoxLoad) -> InertialParams:
    """Mass properties of robot + box about the combined CoM (robot body frame).

    Args:
        model: The robot (mass and inertia about its CoM).
        box: The held box.

    Returns:
        :class:`InertialParams` with ``p_off`` relative to the robot CoM.
    """
    mr, mb = model.mass, box.mass
    cb = box.centre_in_body + box.com_offset
    m = mr + mb
    p_off = mb * cb / m
    j_s = parallel_axis(model.inertia_matrix, mr, -p_off) + parallel_axis(box.inertia, mb,
                                                                         cb - p_off)
    return InertialParams(mass=m, com_offset=p_off, inertia_com=j_s)


def sample_ctb_loads(
    count: int, model: CobotModel, rng: np.random.Generator, ctb_type: str = "0.5"
) -> list[InertialParams]:
    """``count`` combined robot + CTB parameter sets."""
    return [combine_robot_and_box(model, sample_ctb_box(model, rng, ctb_type=ctb_type))
            for _ in range(count)]

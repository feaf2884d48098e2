"""Finite Fourier series trajectories of eq. 25 and their linear coefficient maps.

Each pose coordinate ``X_i`` (``X = [x, y, z, phi, theta, psi]``) is

    X_i(t)      = a_i0 + sum_k  a_ik/(w_f k) sin(w_f k t) - b_ik/(w_f k) cos(w_f k t)
    X_i_dot(t)  =        sum_k  a_ik cos(w_f k t) + b_ik sin(w_f k t)
    X_i_ddot(t) =        sum_k -a_ik w_f k sin(w_f k t) + b_ik w_f k cos(w_f k t)

with ``w_f = 2 pi / T_f`` and ``k = 1..n``: ``a_ik, b_ik`` are *velocity*
coefficients (docs/architecture.md#notes-on-the-papers-equations). Rest-to-rest at
both ends of the period (eq. 27) is ``X(0) = 0, X_dot(0) = 0, X_ddot(0) = 0``, the
same conditions holding at ``t = T_f`` by periodicity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from agents.estimation.euler import body_rates_zyx


def harmonic_basis(
    period: float, n_harmonics: int, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maps from position-series coefficients to X, X_dot, X_ddot at times ``t``.

    The position series is written ``c0 + sum_k A_k cos(k w t) + B_k sin(k w t)``
    and the coefficient vector is ``c = [c0, A_1..A_n, B_1..B_n]``.

    Args:
        period: T_f in s.
        n_harmonics: n.
        t: Sample times, shape ``(N,)``.

    Returns:
        ``(Bx, Bv, Ba)``, each of shape ``(N, 2n+1)``, with ``X = Bx @ c`` etc.
    """
    t = np.asarray(t, dtype=float)
    wk = 2.0 * np.pi / period * np.arange(1, n_harmonics + 1)
    arg = np.outer(t, wk)
    c, s = np.cos(arg), np.sin(arg)
    one = np.ones((t.size, 1))
    zero = np.zeros((t.size, 1))
    bx = np.hstack([one, c, s])
    bv = np.hstack([zero, -s * wk, c * wk])
    ba = np.hstack([zero, -c * wk**2, -s * wk**2])
    return bx, bv, ba


@dataclass(frozen=True)
class FourierTrajectory:
    """A six-coordinate finite Fourier series trajectory (eq. 25).

    Attributes:
        period: T_f in s.
        offset: a_i0, shape ``(6,)``.
        a: Velocity cosine coefficients a_ik, shape ``(6, n)``.
        b: Velocity sine coefficients b_ik, shape ``(6, n)``.
    """

    period: float
    offset: np.ndarray
    a: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        if not np.isfinite(self.period) or self.period <= 0:
            raise ValueError(f"FourierTrajectory.period must be > 0, got {self.period}")
        off = np.array(self.offset, dtype=float).reshape(6)
        a = np.array(self.a, dtype=float)
        b = np.array(self.b, dtype=float)
        if a.ndim != 2 or a.shape[0] != 6 or a.shape != b.shape:
            raise ValueError(f"FourierTrajectory.a and .b must both be (6, n), got {a.shape}, "
                             f"{b.shape}")
        for arr in (off, a, b):
            if not np.all(np.isfinite(arr)):
                raise ValueError("FourierTrajectory coefficients must be finite")
            arr.setflags(write=False)
        object.__setattr__(self, "period", float(self.period))
        object.__setattr__(self, "offset", off)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)

    @property
    def n_harmonics(self) -> int:
        """Number of harmonics n."""
        return int(self.a.shape[1])

    @property
    def omega_f(self) -> float:
        """Fundamental angular frequency w_f = 2 pi / T_f in rad/s."""
        return 2.0 * np.pi / self.period

    @property
    def delta(self) -> np.ndarray:
        """The coefficient vector delta: per coordinate ``[a_i0, a_i1..a_in, b_i1..b_in]``."""
        return np.hstack([self.offset[:, None], self.a, self.b]).reshape(-1)

    def position_coefficients(self) -> np.ndarray:
        """Position-series coefficients ``[c0, A_1..A_n, B_1..B_n]`` per coordinate, (6, 2n+1)."""
        wk = self.omega_f * np.arange(1, self.n_harmonics + 1)
        return np.hstack([self.offset[:, None], -self.b / wk, self.a / wk])

    @classmethod
    def from_position_coefficients(cls, period: float, coeffs: np.ndarray) -> FourierTrajectory:
        """Inverse of :meth:`position_coefficients` (coeffs shape ``(6, 2n+1)``)."""
        coeffs = np.asarray(coeffs, dtype=float)
        n = (coeffs.shape[1] - 1) // 2
        wk = 2.0 * np.pi / period * np.arange(1, n + 1)
        return cls(period=period, offset=coeffs[:, 0], a=coeffs[:, n + 1:] * wk,
                   b=-coeffs[:, 1:n + 1] * wk)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Analytic X, X_dot, X_ddot of eq. 25.

        Args:
            t: Times in s, shape ``(N,)``.

        Returns:
            ``(X, X_dot, X_ddot)``, each of shape ``(N, 6)``.
        """
        bx, bv, ba = harmonic_basis(self.period, self.n_harmonics, np.atleast_1d(t))
        c = self.position_coefficients()
        return bx @ c.T, bv @ c.T, ba @ c.T

    def shifted(self, origin: np.ndarray) -> FourierTrajectory:
        """The same motion starting from pose ``origin`` instead of zero."""
        return FourierTrajectory(self.period, self.offset + np.asarray(origin, dtype=float),
                                 self.a, self.b)

    def rest_violation(self, origin: np.ndarray | None = None) -> float:
        """Largest |X - origin|, |X_dot|, |X_ddot| at t = 0 and t = T_f (eq. 27).

        Args:
            origin: Rest pose (6,); zeros by default, as in eq. 27.
        """
        org = np.zeros(6) if origin is None else np.asarray(origin, dtype=float)
        x, v, acc = self.evaluate(np.array([0.0, self.period]))
        return float(np.max(np.abs(np.concatenate([(x - org).ravel(), v.ravel(),
                                                   acc.ravel()]))))

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly dictionary."""
        return {"period": self.period, "offset": self.offset.tolist(), "a": self.a.tolist(),
                "b": self.b.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> FourierTrajectory:
        """Inverse of :meth:`as_dict`."""
        return cls(period=float(data["period"]), offset=np.asarray(data["offset"]),  # type: ignore[arg-type]
                   a=np.asarray(data["a"]), b=np.asarray(data["b"]))


def rest_to_rest_coefficients(
    period: float, free: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full coefficients satisfying eq. 27 exactly from the free ones.

    The free parameters are ``a_ik, b_ik`` for ``k = 2..n``; then
    ``a_i1 = -sum_{k>=2} a_ik`` (zero velocity), ``b_i1 = -sum_{k>=2} k b_ik``
    (zero acceleration) and ``a_i0 = sum_k b_ik / (w_f k)`` (zero position).

    Args:
        period: T_f in s.
        free: Shape ``(6, 2, n-1)``: ``free[:, 0]`` the a's, ``free[:, 1]`` the b's.

    Returns:
        ``(offset (6,), a (6, n), b (6, n))``.
    """
    free = np.asarray(free, dtype=float)
    n = free.shape[2] + 1
    k = np.arange(2, n + 1)
    a = np.concatenate([-free[:, 0].sum(axis=1, keepdims=True), free[:, 0]], axis=1)
    b = np.concatenate([-(free[:, 1] * k).sum(axis=1, keepdims=True), free[:, 1]], axis=1)
    wk = 2.0 * np.pi / period * np.arange(1, n + 1)
    offset = (b / wk).sum(axis=1)
    return offset, a, b


@dataclass(frozen=True)
class ReferenceArrays:
    """A Fourier trajectory sampled on a uniform grid as controller references.

    Attributes:
        dt: Grid step (s); row ``j`` is at ``j dt``.
        position, velocity, acceleration: World frame (n, 3).
        quaternion: Body-to-world attitude, scalar last (n, 4).
        rate, rate_dot: Body angular velocity and acceleration (n, 3).
    """

    dt: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    quaternion: np.ndarray
    rate: np.ndarray
    rate_dot: np.ndarray

    @classmethod
    def sample(cls, trajectory: FourierTrajectory, dt: float, n: int) -> ReferenceArrays:
        """Rows ``0..n-1`` of ``trajectory`` (periodic beyond its period)."""
        t = np.arange(n) * dt
        x, xd, xdd = trajectory.evaluate(t)
        quat = Rotation.from_euler("ZYX", x[:, [5, 4, 3]]).as_quat()
        quat[quat[:, 3] < 0] *= -1.0
        w, wd = body_rates_zyx(x[:, 3:6], xd[:, 3:6], xdd[:, 3:6])
        return cls(dt, x[:, :3], xd[:, :3], xdd[:, :3], quat, w, wd)

    def index(self, t: float) -> int:
        """Row of time ``t`` (must lie on the grid)."""
        j = round(t / self.dt)
        if abs(j * self.dt - t) > 1e-6 * self.dt + 1e-9:
            raise ValueError(f"time {t} is not on the reference grid of step {self.dt}")
        return int(j)

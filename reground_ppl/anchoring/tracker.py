"""Each anchor's position tracker: a filterpy ``KalmanFilter`` with a constant-velocity model in 3-D.

State ``x = [p_x, v_x, p_y, v_y, p_z, v_z]`` (filterpy's ``order_by_dim`` layout), measurement
``z = H x = [p_x, p_y, p_z]`` (the percept's position in the table frame). Between frames,

.. math:: x_{t+Δ} = F(Δ)\\,x_t,\\quad F(Δ) = \\mathrm{diag}_3\\begin{pmatrix}1 & Δ\\\\ 0 & 1\\end{pmatrix},
   \\qquad Q(Δ) = σ_a^2\\,\\mathrm{diag}_3\\begin{pmatrix}Δ^4/4 & Δ^3/2\\\\ Δ^3/2 & Δ^2\\end{pmatrix},

(white-noise acceleration of variance ``σ_a²``). A candidate percept at ``z`` is gated by its
squared Mahalanobis distance under the prediction,

.. math:: d^2 = (z - Hx)^T S^{-1} (z - Hx),\\qquad S = H P H^T + R,

accepted when ``d² ≤ χ²_3(1 − α)``. While an anchor goes unseen (occluded) only the prediction
runs, so ``P`` and hence the gate grow with the time since it was last seen: an object put back a
little away from where it vanished is still re-acquired. The growth is capped: a kitchen object
does not wander off on its own, so each position standard deviation is limited to ``σ_max``
(by the congruence ``P ← D P D`` with ``D`` diagonal, which keeps ``P`` positive definite) and an
object reappearing across the table is a new percept, not the lost anchor. ``D`` scales an axis's
position *and* velocity by the same ``s = σ_max / σ_p``, so the gain from a position innovation to
the velocity, ``K_v ≈ P_{pv} / P_{pp}`` (``≈ 2/Δ`` after ``Δ`` unseen), is the one the uncapped
filter has: an object found 5 cm from where it was 5 s ago moved 5 cm in 5 s. (Scaling the position
alone would divide ``P_{pp}`` by ``s²`` and ``P_{pv}`` by ``s`` only, multiplying that gain by
``1/s``: the 5 cm became a 2 m/s velocity and the next frame's prediction 40 cm off.)
"""

from __future__ import annotations

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy.stats import chi2

__all__ = ["AnchorTracker", "GATE_CHI2"]

GATE_CHI2 = float(chi2.ppf(0.9999, df=3))  # ≈ 21.1: a true match falls outside once in 10⁴


class AnchorTracker:
    """Constant-velocity Kalman filter over an anchor's 3-D position (table frame)."""

    def __init__(self, position, t: float, sigma_measure: float = 0.01, sigma_accel: float = 0.5,
                 sigma_velocity: float = 0.2, max_speed: float = 2.0, sigma_max: float = 0.06):
        self.kf = KalmanFilter(dim_x=6, dim_z=3)
        p = np.asarray(position, dtype=float)
        self.kf.x = np.array([p[0], 0.0, p[1], 0.0, p[2], 0.0])
        self.kf.P = np.diag([sigma_measure**2, sigma_velocity**2] * 3)
        self.kf.H = np.zeros((3, 6))
        self.kf.H[0, 0] = self.kf.H[1, 2] = self.kf.H[2, 4] = 1.0
        self.kf.R = np.eye(3) * sigma_measure**2
        self.sigma_accel = sigma_accel
        self.max_speed = max_speed
        self.sigma_max = sigma_max
        self.t = float(t)

    # --- the filter --------------------------------------------------------------------------
    def predict(self, t: float) -> None:
        """Advance the state to time ``t`` (no-op when ``t`` is not later)."""
        dt = float(t) - self.t
        if dt <= 0:
            return
        F = np.kron(np.eye(3), np.array([[1.0, dt], [0.0, 1.0]]))
        Q = Q_discrete_white_noise(dim=2, dt=dt, var=self.sigma_accel**2, block_size=3, order_by_dim=True)
        self.kf.predict(F=F, Q=Q)
        sd = np.sqrt(np.diag(self.kf.P))
        scale = np.ones(6)
        for i in (0, 2, 4):
            if sd[i] > self.sigma_max:  # the axis's position and velocity rows together
                scale[i] = scale[i + 1] = self.sigma_max / sd[i]
        if (scale < 1).any():
            self.kf.P = self.kf.P * np.outer(scale, scale)
        self.t = float(t)

    def update(self, position) -> None:
        """The Kalman update with a measured ``position``; the velocity is capped (a kitchen object is not a
        projectile)."""
        self.kf.update(np.asarray(position, dtype=float))
        # a kitchen object is not a projectile: cap the velocity so a noisy jump is not extrapolated
        v = self.kf.x[[1, 3, 5]]
        speed = float(np.linalg.norm(v))
        if speed > self.max_speed:
            self.kf.x[[1, 3, 5]] = v * (self.max_speed / speed)

    # --- gating ------------------------------------------------------------------------------
    @property
    def position(self) -> np.ndarray:
        """The estimated position ``(x, y, z)``."""
        return self.kf.x[[0, 2, 4]].copy()

    @property
    def velocity(self) -> np.ndarray:
        """The estimated velocity ``(vx, vy, vz)``."""
        return self.kf.x[[1, 3, 5]].copy()

    def innovation_covariance(self) -> np.ndarray:
        """The innovation covariance ``S = H P H^T + R`` of a position measurement."""
        H, P, R = self.kf.H, self.kf.P, self.kf.R
        return H @ P @ H.T + R

    def mahalanobis2(self, positions) -> np.ndarray:
        """Squared Mahalanobis distances of ``(N, 3)`` positions from the predicted measurement."""
        z = np.atleast_2d(np.asarray(positions, dtype=float))
        y = z - self.position
        S_inv = np.linalg.inv(self.innovation_covariance())
        return np.einsum("ni,ij,nj->n", y, S_inv, y)

    def gate(self, positions, threshold: float = GATE_CHI2) -> np.ndarray:
        """Which of ``positions`` fall inside the Mahalanobis gate (squared distance ≤ ``threshold``, the χ²
        99.99 % point for 3 degrees of freedom)."""
        return self.mahalanobis2(positions) <= threshold

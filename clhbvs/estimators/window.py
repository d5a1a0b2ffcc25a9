"""The data side of composite learning: the excitation window Ψ_e (32), its regularised
inverse Ψ_ϱ⁺ (33) and the regressor filter. Shared by every estimator kind."""

from __future__ import annotations

from collections import deque

import numpy as np

from clhbvs.lapack import dsyev


def regularized_inverse(Psi: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """(33): Ψ_ϱ⁺ = U diag(1 / max(λ_i, ϱ)) Uᵀ for Ψ = U Σ Uᵀ (symmetric PSD).

    Returns (Ψ_ϱ⁺, eigenvalues of Ψ in ascending order).
    """
    lam, U, info = dsyev(Psi)  # LAPACK directly: a third cheaper than np.linalg.eigh at 11×11
    if info != 0:
        raise np.linalg.LinAlgError(f"eigendecomposition of Ψ_e failed (LAPACK info {info})")
    return (U / np.maximum(lam, rho)) @ U.T, lam


class ExcitationWindow:
    """Ψ_e(t) = ∫_{t−τ_d}^{t} Φ Φᵀ dζ for t < T_e, frozen at T_e afterwards; likewise ∫ Φ y.

    Discretised with the control period dt (rectangle rule); samples older than τ_d leave the
    window. ``Psi_y`` equals Ψ_e θ when the data are exact (11).
    """

    def __init__(self, t_e: float, tau_d: float, dt: float):
        self.t_e, self.dt = t_e, dt
        self.n_window = max(1, int(round(tau_d / dt)))
        self.restart(0.0, t_e)

    def restart(self, t: float, t_e: float) -> None:
        """Empty the window and learn again, to freeze at t_e (a new experiment from t)."""
        self.t_e = t_e
        self.Psi = np.zeros((11, 11))
        self.Psi_y = np.zeros(11)
        self._buf: deque[tuple[np.ndarray, np.ndarray]] = deque()
        self.frozen = False
        self.t_frozen: float | None = None
        self.t_started = t

    def freeze(self, t: float) -> None:
        self.frozen, self.t_frozen = True, t
        self._buf.clear()

    def add(self, t: float, Phi: np.ndarray, y: np.ndarray) -> bool:
        """Add the sample at time t (Φ: (11, 3), y: (3,)). Returns True if Ψ_e changed."""
        if self.frozen:
            return False
        if t >= self.t_e - 1e-9:
            self.freeze(t)
            return False
        dPsi = (Phi @ Phi.T) * self.dt
        dPsi_y = (Phi @ y) * self.dt
        self.Psi += dPsi
        self.Psi_y += dPsi_y
        self._buf.append((dPsi, dPsi_y))
        if len(self._buf) > self.n_window:
            old, old_y = self._buf.popleft()
            self.Psi -= old
            self.Psi_y -= old_y
        return True


class RegressorFilter:
    """Two cascaded first-order low-pass filters applied to Φ and y alike.

    (11) is linear in the lifted data (γ, γηᵀ), so any linear filter F keeps F[Φ]ᵀθ = F[y]
    exact while shrinking the white pixel noise that enters Ψ_e (whose errors-in-variables bias
    grows like σ²/λ_min). The state starts at the first sample. ``time_constant_s = 0``: off.
    """

    def __init__(self, time_constant_s: float, dt: float):
        self.a = dt / (time_constant_s + dt) if time_constant_s > 0 else 1.0
        self._state: list[np.ndarray] | None = None

    def __call__(self, Phi: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.concatenate([Phi.reshape(-1), y])
        if self._state is None:
            self._state = [x.copy(), x.copy()]
        s1, s2 = self._state
        s1 += self.a * (x - s1)
        s2 += self.a * (s1 - s2)
        return s2[:33].reshape(11, 3), s2[33:]

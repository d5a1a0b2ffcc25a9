"""Parameter estimation: the composite learning law (32)–(34) and the two baselines.

* ``composite``: (34) with the windowed excitation matrix Ψ_e frozen at T_e and the
  regularised inverse Ψ_ϱ⁺ of (33);
* ``gradient``: the same law without the composite term (κ = 0), i.e. classic adaptive HBVS;
* ``fixed``: θ̂ held at the calibrated reference θ̂_r (the ViSP-style baseline).

Ψ_e is always accumulated (from the data of Q_e only, the one point whose base coordinates the
controller knows) so that λ_min(Ψ_e) and ξ can be logged for every kind.
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.linalg.lapack import dsyev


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


class Estimator:
    """θ̂ with the update (34); ``kind`` selects composite / gradient / fixed."""

    def __init__(
        self,
        kind: str,
        theta0: np.ndarray,
        gamma: float,
        kappa: float,
        rho: float,
        t_e: float,
        tau_d: float,
        dt: float,
        filter_time_constant_s: float = 0.0,
        d34: float = 1.0,
        window: str = "fixed",
        sigma: float | None = None,
        window_timeout_s: float | None = None,
        scale_recovery: bool = False,
        scale_delay_s: float = 5.0,
    ):
        """``window``: ``fixed`` freezes Ψ_e at T_e (the paper); ``excitation`` freezes it when
        λ_min(Ψ_e) first reaches ``sigma`` (Definition 1), or at ``window_timeout_s``.
        ``scale_recovery``: ``scale_delay_s`` after the freeze, divide θ̂ and d34 by the scale
        of R̂ (its singular values must be 1), fixing the d34 scale ambiguity of (8)."""
        if kind not in ("composite", "gradient", "fixed"):
            raise ValueError(f"unknown estimator kind {kind!r}")
        if window not in ("fixed", "excitation"):
            raise ValueError(f"unknown learning window {window!r}")
        self.kind = kind
        self.theta_hat = np.array(theta0, float)
        self.d34 = float(d34)
        self.gamma, self.rho, self.dt = gamma, rho, dt
        self.kappa = kappa if kind == "composite" else 0.0
        self.window_mode, self.sigma = window, rho if sigma is None else sigma
        self.timeout = window_timeout_s
        self.scale_recovery, self.scale_delay = scale_recovery, scale_delay_s
        self.t_e, self.tau_d = t_e, tau_d
        t_freeze = t_e if window == "fixed" else np.inf
        self.window = ExcitationWindow(t_freeze, tau_d, dt)
        self.filter = RegressorFilter(filter_time_constant_s, dt)
        self._filter_tc = filter_time_constant_s
        self._Psi_rho_inv, _ = regularized_inverse(self.window.Psi, rho)
        self._lam_min = 0.0
        self.events: list[tuple[float, str, str]] = []  # drained by the experiment loop
        self._scale_done = False  # the scale-recovered event is written once

    def restart_learning(self, t: float, why: str) -> None:
        """Forget Ψ_e and learn again from t (e.g. after the camera moved)."""
        t_freeze = t + self.t_e if self.window_mode == "fixed" else np.inf
        self.window.restart(t, t_freeze)
        self.filter = RegressorFilter(self._filter_tc, self.dt)
        self._Psi_rho_inv, _ = regularized_inverse(self.window.Psi, self.rho)
        self._lam_min = 0.0
        self.events.append((t, "learning_restarted", why))

    def _maybe_freeze(self, t: float) -> None:
        w = self.window
        if w.frozen or self.window_mode != "excitation":
            return
        if self._lam_min >= self.sigma and t - w.t_started >= self.dt:
            w.freeze(t)
            self.events.append(
                (
                    t,
                    "learning_window_frozen",
                    f"λ_min(Ψ_e) = {self._lam_min:.4g} ≥ σ = {self.sigma:g}",
                )
            )
        elif self.timeout is not None and t - w.t_started >= self.timeout:
            w.freeze(t)
            self.events.append(
                (
                    t,
                    "learning_window_frozen",
                    f"timeout after {self.timeout:g} s, λ_min(Ψ_e) = "
                    f"{self._lam_min:.4g} < σ = {self.sigma:g}",
                )
            )

    def _maybe_recover_scale(self, t: float) -> None:
        w = self.window
        if not (self.scale_recovery and w.frozen and t >= w.t_frozen + self.scale_delay):
            return
        R_hat = np.vstack([self.theta_hat[0:3], self.theta_hat[4:7], self.theta_hat[8:11]])
        c = float(np.mean(np.linalg.svd(R_hat, compute_uv=False)))
        if not np.isfinite(c) or c <= 0 or abs(c - 1.0) < 1e-12:
            return
        first = not self._scale_done
        self.theta_hat = self.theta_hat / c
        self.d34 /= c
        w.Psi_y = w.Psi_y / c  # Ψ_e θ with y ∝ d34
        self._scale_done = True
        if first:
            self.events.append((t, "scale_recovered", f"c = {c:.6f}, d34 → {self.d34:.6f}"))

    @property
    def psi_min_eig(self) -> float:
        return self._lam_min

    def xi(self) -> np.ndarray:
        """(32): ξ = Ψ_e θ̂ − Ψ_e θ, with Ψ_e θ = ∫ Φ y dζ."""
        return self.window.Psi @ self.theta_hat - self.window.Psi_y

    def step(
        self, t: float, Phi: np.ndarray, y: np.ndarray, Y1_qdot: np.ndarray, Y2_Kp_ev: np.ndarray
    ) -> np.ndarray:
        """One Euler step of (34): θ̂̇ = Γ(Y1 q̇ − Y2 K_p e_v − κ Ψ_ϱ⁺ ξ).  Returns ξ used."""
        was_frozen = self.window.frozen
        if not was_frozen and self.window.add(t, *self.filter(Phi, y)):
            self._Psi_rho_inv, lam = regularized_inverse(self.window.Psi, self.rho)
            self._lam_min = float(lam[0])
            self._maybe_freeze(t)
        if self.window.frozen and not was_frozen and self.window_mode == "fixed":
            self.events.append(
                (t, "learning_window_frozen", f"T_e reached, λ_min(Ψ_e) = {self._lam_min:.4g}")
            )
        self._maybe_recover_scale(t)
        xi = self.xi()
        if self.kind == "fixed":
            return xi
        theta_dot = self.gamma * (Y1_qdot - Y2_Kp_ev - self.kappa * (self._Psi_rho_inv @ xi))
        self.theta_hat = self.theta_hat + self.dt * theta_dot
        return xi

"""What every estimator kind shares: θ̂, the learning window Ψ_e, ξ (32), the events, the
beyond-the-paper window and scale options. A kind supplies only ``theta_dot``.

Ψ_e is always accumulated (from the data of Q_e only, the one point whose base coordinates the
controller knows) so that λ_min(Ψ_e) and ξ can be logged for every kind.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from clhbvs.estimators.window import ExcitationWindow, RegressorFilter, regularized_inverse

if TYPE_CHECKING:
    from clhbvs.config import EstimatorConfig


@dataclass(frozen=True, slots=True)
class LearningSample:
    """The data of one measured tick that an estimator may use."""

    t: float
    Phi: np.ndarray  # Φ(p_e, bx) (11, 3), (9)
    y: np.ndarray  # y(p_e, bx) (3,), (9)
    Y1_qdot: np.ndarray  # Y1 q̇ (11,), Property 2 (27)
    Y2_Kp_ev: np.ndarray  # Y2 K_p e_v (11,), Property 3 (28)
    # for estimators that use more than (9): the tag's measured pixels (4, 2), its corners in {B}
    # from the controller's kinematics (4, 3), and the intrinsics K̂ the pixels are in
    pixels: np.ndarray | None = None
    points_base: np.ndarray | None = None
    K: np.ndarray | None = None


class WindowedEstimator:
    """θ̂ with an Euler step of ``theta_dot`` at the control period; Ψ_e frozen at T_e
    (``window: at_t_e``, the paper) or when λ_min(Ψ_e) first reaches σ (``excitation``,
    Definition 1), or at ``window_timeout_s``. ``scale_recovery``: ``scale_delay_s`` after the
    freeze, divide θ̂ and d34 by the scale of R̂ (its singular values must be 1), fixing the
    d34 scale ambiguity of (8)."""

    uses_corners = False  # does theta_dot read LearningSample.points_base (else not computed)

    def __init__(self, cfg: EstimatorConfig, theta0: np.ndarray, d34: float, dt: float):
        self.theta_hat = np.array(theta0, float)
        self.d34 = float(d34)
        self.gamma, self.rho, self.dt = cfg.gamma, cfg.rho, dt
        self.window_mode = cfg.window
        self.sigma = cfg.rho if cfg.sigma is None else cfg.sigma
        self.timeout = cfg.window_timeout_s
        self.scale_recovery, self.scale_delay = cfg.scale_recovery, cfg.scale_delay_s
        self.t_e, self.tau_d = cfg.t_e_s, cfg.tau_d_s
        t_freeze = self.t_e if self.window_mode == "at_t_e" else np.inf
        self.window = ExcitationWindow(t_freeze, self.tau_d, dt)
        self._filter_tc = cfg.regressor_filter_s
        self.filter = RegressorFilter(self._filter_tc, dt)
        self._Psi_rho_inv, _ = regularized_inverse(self.window.Psi, self.rho)
        self._lam_min = 0.0
        self.events: list[tuple[float, str, str]] = []  # (t, kind, detail), drained by the loop
        self._scale_done = False  # the scale-recovered event is written once

    def theta_dot(self, s: LearningSample, xi: np.ndarray) -> np.ndarray | None:
        """θ̂̇ at this sample (None: θ̂ does not move). The one method a kind must supply."""
        raise NotImplementedError

    def restart_learning(self, t: float, why: str) -> None:
        """Forget Ψ_e and learn again from t (e.g. after the camera moved)."""
        t_freeze = t + self.t_e if self.window_mode == "at_t_e" else np.inf
        self.window.restart(t, t_freeze)
        self.filter = RegressorFilter(self._filter_tc, self.dt)
        self._Psi_rho_inv, _ = regularized_inverse(self.window.Psi, self.rho)
        self._lam_min = 0.0
        self.events.append((t, "learning_restarted", why))

    def _maybe_freeze(self, t: float) -> None:
        w = self.window
        if w.frozen or self.window_mode != "excitation":
            return
        lam = f"λ_min(Ψ_e) = {self._lam_min:.4g}"
        if self._lam_min >= self.sigma and t - w.t_started >= self.dt:
            w.freeze(t)
            self.events.append((t, "learning_window_frozen", f"{lam} ≥ σ = {self.sigma:g}"))
        elif self.timeout is not None and t - w.t_started >= self.timeout:
            w.freeze(t)
            why = f"timeout after {self.timeout:g} s, {lam} < σ = {self.sigma:g}"
            self.events.append((t, "learning_window_frozen", why))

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

    def step(self, s: LearningSample) -> np.ndarray:
        """Add the sample to Ψ_e, then one Euler step of ``theta_dot``. Returns the ξ used."""
        t = s.t
        was_frozen = self.window.frozen
        if not was_frozen and self.window.add(t, *self.filter(s.Phi, s.y)):
            self._Psi_rho_inv, lam = regularized_inverse(self.window.Psi, self.rho)
            self._lam_min = float(lam[0])
            self._maybe_freeze(t)
        if self.window.frozen and not was_frozen and self.window_mode == "at_t_e":
            why = f"T_e reached, λ_min(Ψ_e) = {self._lam_min:.4g}"
            self.events.append((t, "learning_window_frozen", why))
        self._maybe_recover_scale(t)
        xi = self.xi()
        theta_dot = self.theta_dot(s, xi)
        if theta_dot is not None:
            self.theta_hat = self.theta_hat + self.dt * theta_dot
        return xi

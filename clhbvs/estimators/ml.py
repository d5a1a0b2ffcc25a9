"""Beyond the paper: (34) fed by the maximum-likelihood camera pose instead of ∫Φy.

The paper's ξ = Ψ_e θ̂ − ∫Φy carries the measured pixels inside the regressor, so its zero is
biased (errors in variables), and Φ uses one point and 11 free entries of D although K is
calibrated and D = [R t] has 6. ``RigidML`` keeps (34) and Ψ_e, and replaces the data term:

    ξ_ml = Ψ_e (θ̂ − θ_ml),   θ_ml = θ(R̂_ml, t̂_ml),

with (R̂_ml, t̂_ml) the maximum-likelihood pose under white pixel noise — Levenberg–Marquardt on
the reprojection error of every measured corner so far (a growing window: consistent, its
error → 0 as information grows; PoseFit keeps its cost a tick flat), started from the DLT
solution Ψ_e⁻¹∫Φy projected onto SE(3) once λ_min(Ψ_e) ≥ σ (Q_e alone), or — with the four
corners — from the tag's pose in the first half second (planar PnP: the information of the
homography that (9) leaves unused). Until then ξ is the paper's. d34 is estimated (t̂_z) unless
``ml_d34: given``.

Stability: with θ̃ = θ̂ − θ, ξ_ml = Ψ_e θ̃ − Ψ_e (θ_ml − θ), so V̇ of the paper's proof gains the
cross term κ θ̃ᵀ Ψ_ϱ⁺Ψ_e (θ_ml − θ): θ̃ converges to a ball of radius ∝ ‖θ_ml − θ‖ instead of
to 0, and that radius is the ML error, which vanishes without noise (then (34)'s exponential
convergence is unchanged) and shrinks like the Cramér–Rao bound with noise. The update stays
bounded (Ψ_ϱ⁺Ψ_e ⪯ I).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from clhbvs.estimators.base import Data, QeRegressor, TagCorners
from clhbvs.estimators.composite import CompositeLearning, CompositeOptions
from clhbvs.frames import rotvec_to_matrix
from clhbvs.information import DataModel, jacobian_rigid


class MLOptions(CompositeOptions):
    """estimator.kind ml (beyond the paper): ξ from the maximum-likelihood pose D = [R t]."""

    kind: Literal["ml"] = Field(  # type: ignore[assignment]
        "ml", description="the estimator kind (estimators/: composite, fixed, gradient, ml)"
    )
    ml_points: Literal["tag", "qe"] = Field(
        "tag", description="the pixels it uses, tag (four corners) or qe (Q_e's only)"
    )
    ml_d34: Literal["estimate", "given"] = Field(
        "estimate",
        description="d34 estimated with the pose, or given (the configured d34)",
    )
    ml_every_ticks: Annotated[int, Field(strict=True, ge=1, le=1000)] = Field(
        3,
        description="a step on all data every n ticks (Gauss–Newton from the kept normal "
        "equations; all points read again when the estimate moved its std)",
    )

    def data_model(self) -> DataModel:
        """What it learns from, for its Cramér–Rao bound: every measured tick, rigid D."""
        return DataModel(self.ml_points, "all", "rigid", self.ml_d34 == "given")


def rigid_from_dlt(D_lin: np.ndarray) -> np.ndarray:
    """The nearest D = [R t], R ∈ SO(3), to a DLT estimate known up to scale (3, 4)."""
    D_lin = np.asarray(D_lin, float)
    if np.linalg.det(D_lin[:, :3]) < 0:
        D_lin = -D_lin
    U, s, Vt = np.linalg.svd(D_lin[:, :3])
    R = U @ Vt
    return np.hstack([R, D_lin[:, 3:] / float(np.mean(s))])


def camera_from_tag(K: np.ndarray, pixels: np.ndarray, corners_base: np.ndarray) -> list:
    """The camera poses D = [R t] that put the tag's four corners (known in {B}) at ``pixels``:
    the two solutions of planar PnP (IPPE; a nearly fronto-parallel tag is ambiguous)."""
    import cv2  # here, not at import: the config imports every kind

    c = np.asarray(corners_base, float)
    e1 = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    e3 = np.cross(e1, c[3] - c[0])
    e3 /= np.linalg.norm(e3)
    B = np.vstack([e1, np.cross(e3, e1), e3])  # rows: the plane's axes in {B}
    local = (c - c[0]) @ B.T  # z = 0
    pix = np.ascontiguousarray(pixels, float).reshape(-1, 1, 2)  # OpenCV: N contiguous 2-vectors
    ok, rvecs, tvecs, _ = cv2.solvePnPGeneric(
        np.ascontiguousarray(local).reshape(-1, 1, 3), pix, K, None, flags=cv2.SOLVEPNP_IPPE
    )
    out = []
    for rv, tv in zip(rvecs, tvecs) if ok else ():
        R_cl = cv2.Rodrigues(rv)[0]  # camera ← plane frame; plane ← base: x_l = B(x − c0)
        R = R_cl @ B
        out.append(np.hstack([R, (tv.ravel() - R @ c[0])[:, None]]))
    return out


class PoseFit:
    """Maximum-likelihood D = [R t] from pixels p_i of known base points P_i: Levenberg–
    Marquardt on Σ‖p_i − π(K D x̄_i)‖² (the log-likelihood under white Gaussian noise), in a
    cost that does not grow with the data: the normal equations (JᵀJ, Jᵀr, rᵀr) are kept at a
    linearisation point D_lin, each new point adds its own, and a step is the Gauss–Newton step
    of all data from D_lin. Only when that step moves the estimate more than ``RELINEARISE``
    of its std from D_lin are all points read again (Levenberg–Marquardt from the estimate, then
    a new D_lin): as the data grow the estimate moves less, so these passes thin out — a number
    that grows as the log of the data, not a pass a step. The step differs from the batch
    optimum by the model's curvature times the squared distance to D_lin (≤ its std): far
    inside its bound."""

    RELINEARISE = 1.0  # in the estimate's std (its move from D_lin, δᵀHδ/σ̂²)

    def __init__(self, K: np.ndarray, d34: float | None = None):
        self.K = np.asarray(K, float)
        self.d34 = d34  # None: t_z estimated
        self._P: list[np.ndarray] = []
        self._p: list[np.ndarray] = []
        self.D: np.ndarray | None = None
        self.mu = 1e-3
        self.cost = np.inf
        self._lin: tuple | None = None  # (D_lin, K, H, g, rᵀr): the normal equations there
        self.passes = 0  # reads of all points (Levenberg–Marquardt and relinearisation)

    @property
    def _m(self) -> int:
        return 5 if self.d34 is not None else 6

    def add(self, pixels: np.ndarray, points_base: np.ndarray) -> None:
        P, p = np.asarray(points_base, float), np.asarray(pixels, float)
        self._P.append(P)
        self._p.append(p)
        if self._lin is not None:
            D_lin, K, H, g, rr = self._lin
            J, r = self._normal_terms(D_lin, P, p)
            self._lin = (D_lin, K, H + J.T @ J, g + J.T @ r, rr + float(r @ r))

    def clear(self) -> None:
        self._P, self._p, self.D, self.cost, self._lin = [], [], None, np.inf, None

    @property
    def n_points(self) -> int:
        return sum(len(P) for P in self._P)

    def cost_of(self, D: np.ndarray) -> float:
        P, p = np.concatenate(self._P), np.concatenate(self._p)
        r = self._residual(D, P, p)
        return float(r @ r)

    def start(self, D0: np.ndarray) -> None:
        self.D = np.array(D0, float)
        if self.d34 is not None:
            self.D[2, 3] = self.d34
        self.cost, self._lin = np.inf, None

    def _residual(self, D: np.ndarray, P: np.ndarray, p: np.ndarray) -> np.ndarray:
        Xc = P @ D[:, :3].T + D[:, 3]
        if np.any(Xc[:, 2] <= 1e-6):
            return np.full(p.size, np.inf)
        return (p - (Xc @ self.K.T)[:, :2] / Xc[:, 2:3]).reshape(-1)

    def _normal_terms(self, D: np.ndarray, P: np.ndarray, p: np.ndarray):
        return jacobian_rigid(self.K, D, P).reshape(-1, 6)[:, : self._m], self._residual(D, P, p)

    def iterate(self, n: int = 1) -> None:
        """A step on all data so far (no-op before ``start``): the Gauss–Newton step from D_lin,
        or — the first time, after the K changed, or when that step moved the estimate more
        than RELINEARISE of its std — n Levenberg–Marquardt steps on every point, and D_lin
        there."""
        if self.D is None or not self._P:
            return
        lin = self._lin
        if lin is not None and np.array_equal(lin[1], self.K):
            D_lin, _, H, g, rr = lin
            delta = np.linalg.solve(H + 1e-12 * np.diag(np.diag(H) + 1e-12), g)
            self.D = self._step(delta, D_lin)
            self.cost = rr - float(g @ delta)  # the linearised cost at the new D
            if float(delta @ H @ delta) <= self.RELINEARISE**2 * self.sigma_hat**2:
                return
        self._levenberg_marquardt(n)

    def _levenberg_marquardt(self, n: int) -> None:
        """n Levenberg–Marquardt steps on every point, then the normal equations there."""
        assert self.D is not None
        P, p = np.concatenate(self._P), np.concatenate(self._p)
        self._P, self._p = [P], [p]  # keep one block
        self.passes += 1
        r = self._residual(self.D, P, p)
        cost = float(r @ r)
        for _ in range(n):
            J = self._normal_terms(self.D, P, p)[0]
            H, g = J.T @ J, J.T @ r
            for _ in range(8):  # raise the damping until the step lowers the cost
                delta = np.linalg.solve(H + self.mu * np.diag(np.diag(H) + 1e-12), g)
                D = self._step(delta, self.D)
                r_new = self._residual(D, P, p)
                cost_new = float(r_new @ r_new)
                if cost_new <= cost:
                    self.D, r, cost = D, r_new, cost_new
                    self.mu = max(self.mu / 3.0, 1e-9)
                    break
                self.mu *= 10.0
        self.cost = cost
        J = self._normal_terms(self.D, P, p)[0]
        self._lin = (
            (self.D.copy(), self.K.copy(), J.T @ J, J.T @ r, cost) if np.isfinite(cost) else None
        )

    def _step(self, delta: np.ndarray, D0: np.ndarray) -> np.ndarray:
        D = D0.copy()
        D[:, :3] = rotvec_to_matrix(delta[:3]) @ D[:, :3]
        D[: len(delta) - 3, 3] += delta[3:]
        return D

    @property
    def sigma_hat(self) -> float:
        """Pixel noise std per coordinate from the residuals (cost / (2N − dof))."""
        dof = 2 * self.n_points - self._m
        return float(np.sqrt(self.cost / dof)) if dof > 0 and np.isfinite(self.cost) else np.nan


START_FRAMES = 15  # 0.5 s at 30 fps: enough motion to tell the two PnP solutions apart


class RigidML(CompositeLearning):
    """(34) with ξ_ml = Ψ_e(θ̂ − θ_ml), θ_ml the maximum-likelihood pose (module docstring)."""

    data: ClassVar[tuple[type, ...]] = (QeRegressor, TagCorners)

    def __init__(self, cfg: MLOptions, theta0, d34, dt):
        super().__init__(cfg, theta0, d34, dt)
        self.points, self.every = cfg.ml_points, cfg.ml_every_ticks
        self.fit = PoseFit(np.eye(3), None if cfg.ml_d34 == "estimate" else float(d34))
        self._n = 0

    def restart_learning(self, t: float, why: str) -> None:
        super().restart_learning(t, why)
        self.fit.clear()

    @property
    def theta_ml(self) -> np.ndarray | None:
        D = self.fit.D
        return None if D is None else D.reshape(-1)[:11].copy()

    def xi(self) -> np.ndarray:
        theta_ml = self.theta_ml
        if theta_ml is None:
            return super().xi()
        return self.window.Psi @ (self.theta_hat - theta_ml)

    def step(self, t: float, data: Data) -> np.ndarray:
        self._learn(t, data[TagCorners])
        return super().step(t, data)

    def _first_pose(self, c: TagCorners) -> tuple[np.ndarray | None, str]:
        """(D to start from, how) or (None, ""): with the four corners, planar PnP of this
        frame once ``START_FRAMES`` frames are stored (the stored motion picks between the two
        solutions); with Q_e alone, the DLT Ψ_e⁻¹∫Φy projected onto SE(3) once λ_min(Ψ_e) ≥ σ."""
        if self.points == "tag":
            if self._n < START_FRAMES:
                return None, ""
            cands = camera_from_tag(c.K, c.pixels, c.points_base)
            return min(cands, key=self.fit.cost_of), "the tag's pose (planar PnP)"
        if self._lam_min < self.sigma:
            return None, ""
        theta_lin = np.linalg.solve(self.window.Psi, self.window.Psi_y)
        return rigid_from_dlt(np.append(theta_lin, self.d34).reshape(3, 4)), "the DLT"

    def _learn(self, t: float, c: TagCorners) -> None:
        n = 1 if self.points == "qe" else len(c.pixels)
        self.fit.K = c.K
        self.fit.add(c.pixels[:n], c.points_base[:n])
        self._n += 1
        if self.fit.D is None:
            D0, how = self._first_pose(c)
            if D0 is None:
                return
            self.fit.start(D0)
            self.fit.iterate(10)
            why = f"from {how}, σ̂ = {self.fit.sigma_hat:.3g} px"
            self.events.append((t, "ml_started", why))
        elif self._n % self.every == 0:
            self.fit.iterate(1)
        else:
            return
        if self.fit.d34 is None and self.fit.D is not None:
            self.d34 = float(self.fit.D[2, 3])

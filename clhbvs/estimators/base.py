"""What every estimator kind shares: θ̂, the learning window Ψ_e, ξ (32), the events, the
beyond-the-paper window and scale options — and the data a kind may ask for.

A kind supplies only ``theta_dot`` and says which data it reads (``data``: classes with a
``provide(tick)`` classmethod; the loop provides exactly those at each measured tick). Ψ_e is
always accumulated (from the data of Q_e only, the one point whose base coordinates the
controller knows) so that λ_min(Ψ_e) and ξ can be logged for every kind.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, Protocol, Self, TypeVar, cast

import numpy as np
from pydantic import Field, field_validator

from clhbvs.camera import Phi, homogeneous, regressor_y
from clhbvs.control import Y1_times_qdot, Y2_times
from clhbvs.estimators.window import ExcitationWindow, RegressorFilter, regularized_inverse
from clhbvs.information import PAPER_DATA, DataModel
from clhbvs.options import NonNegFloat, Options, PosFloat, StrictBool

# the order of the options in a resolved config: the kind, the law's gains, the window, the
# extras, then whatever a kind adds
DUMP_ORDER = (
    "kind", "gamma", "kappa", "rho", "t_e_s", "tau_d_s", "theta0", "d34", "d34_scale",
    "regressor_filter_s", "window", "sigma", "window_timeout_s", "scale_recovery",
    "scale_delay_s", "change_detection", "change_threshold",
)  # fmt: skip


class WindowOptions(Options):
    """Options every kind has: the learning window Ψ_e and what watches it."""

    kind: str
    d34: Literal["reference", "truth"] | PosFloat = Field(
        "reference",
        description="d34 the law uses: a number (m), reference (from D̂_r, as the paper) or truth",
    )
    d34_scale: PosFloat = Field(
        1.0, description="multiplies the chosen d34 (a deliberate prior error)"
    )
    rho: PosFloat = Field(
        3.0, description="ϱ of (33)–(34): threshold of λ_min(Ψ_e) in the bounded update"
    )
    t_e_s: PosFloat = Field(25.0, description="T_e: end of the learning window (s)")
    tau_d_s: PosFloat = Field(
        25.0, description="τ_d: length of the sliding window Ψ_e integrates over (s)"
    )
    regressor_filter_s: NonNegFloat = Field(
        0.0,
        description="time constant of a low-pass of (Φ, y) before Ψ_e (s); 0: the paper's raw law",
    )
    window: Literal["at_t_e", "excitation"] = Field(
        "at_t_e",
        description="at_t_e: Ψ_e frozen at T_e (the paper); beyond the paper, excitation: when "
        "λ_min(Ψ_e) ≥ sigma. The old spelling fixed of at_t_e is accepted, with a warning",
    )
    sigma: PosFloat | None = Field(
        None, description="excitation window: the λ_min(Ψ_e) that freezes it (default ϱ)"
    )
    window_timeout_s: PosFloat | None = Field(
        None, description="excitation window: freeze anyway after this (s)"
    )
    scale_recovery: StrictBool = Field(
        False,
        description="beyond the paper: recover d34 (metric scale) from the orthonormality of R̂",
    )
    scale_delay_s: NonNegFloat = Field(
        5.0, description="scale recovery: this long after the freeze (s)"
    )
    change_detection: StrictBool = Field(
        False,
        description="beyond the paper: restart learning when the prediction error ε_p says the "
        "camera moved",
    )
    change_threshold: PosFloat = Field(
        6.0,
        description="change detection: ratio of the recent mean ‖ε_p‖² to its level after the "
        "freeze that signals a change",
    )

    def initial_theta(self, theta_ref: np.ndarray) -> np.ndarray:
        """θ̂(0): the calibrated θ̂_r (kinds without their own start)."""
        return np.array(theta_ref, float)

    def data_model(self) -> DataModel:
        """What the kind learns from, for its Cramér–Rao bound (metrics' theta_crlb_rel)."""
        return PAPER_DATA

    @field_validator("window", mode="before")
    @classmethod
    def _window_alias(cls, v: Any) -> Any:
        if v == "fixed":
            import warnings

            warnings.warn(
                "estimator.window: 'fixed' is deprecated (it is also an estimator kind); "
                "write 'at_t_e' (Ψ_e frozen at T_e)",
                FutureWarning,
                stacklevel=2,
            )
            return "at_t_e"
        return v

    @field_validator("d34", mode="before")
    @classmethod
    def _d34(cls, v: Any) -> Any:
        if isinstance(v, bool):
            raise ValueError(
                f"got the boolean {v!r} (YAML reads a bare true/yes/on as a boolean): "
                "use a number, 'reference' or 'truth'"
            )
        return v


# θ holds rotation entries in [−1, 1] and a translation in m: |θ0_i| ≤ 1e3 is generous
ThetaEntry = Annotated[float, Field(strict=True, ge=-1e3, le=1e3, allow_inf_nan=False)]


class AdaptiveOptions(WindowOptions):
    """Options of the kinds whose θ̂ moves by a gradient law: its start and its gain."""

    theta0: Annotated[list[ThetaEntry], Field(min_length=11, max_length=11)] = Field(
        description="θ̂(0): 11 numbers (rotation entries dimensionless, θ_4, θ_8 in m)"
    )
    gamma: PosFloat = Field(0.4, description="Γ = γ I of (34)")

    def initial_theta(self, theta_ref: np.ndarray) -> np.ndarray:
        return np.array(self.theta0, float)


@dataclass(frozen=True, slots=True)
class Tick:
    """What the controller knows at one measured control tick: the input of every data item.
    Kinematics (``kin`` now, ``kin_image`` where the image was exposed) are the controller's,
    from its joint reading; pixels are in K̂'s undistorted pinhole frame."""

    t: float
    pixels: np.ndarray  # (4, 2) measured
    K: np.ndarray  # K̂
    P_tag: np.ndarray  # (4, 3) the tag's points in its frame (nominal)
    kin: Any  # robot.Kinematics now
    kin_image: Any  # robot.Kinematics at the image's timestamp
    qd: np.ndarray  # (7,) measured joint velocity
    e_v: np.ndarray  # (3,) (18)
    law: Any  # control.LawOutput of this tick
    d34: float  # the d34 the estimator holds before this tick's update
    q_image: np.ndarray | None = None  # (7,) the joint reading at the image's timestamp
    T_hand_tag: np.ndarray | None = None  # (4, 4) the tag's mount on the hand (nominal)
    height: int = 480  # the image's rows
    pixels_raw: np.ndarray | None = None  # (4, 2) as the camera gave them (None: ``pixels``)
    dist: tuple[float, ...] = (0.0,) * 5  # the lens estimate ``pixels`` were undistorted with


class DataItem(Protocol):
    @classmethod
    def provide(cls, tick: Tick) -> Self: ...


@dataclass(frozen=True, slots=True)
class QeRegressor:
    """The paper's data at Q_e: Φ, y of (9) at the image, Y1 q̇ (27) and Y2 K_p e_v (28)."""

    Phi: np.ndarray  # (11, 3)
    y: np.ndarray  # (3,)
    Y1_qdot: np.ndarray  # (11,)
    Y2_Kp_ev: np.ndarray  # (11,)

    @classmethod
    def provide(cls, tick: Tick) -> QeRegressor:
        """Φ, y pair the measured pixel with the kinematics at the image; the gradient terms
        use the tick's kinematics and the pixel the law was given, as the law does."""
        kin, law, p = tick.kin, tick.law, tick.pixels[0]
        p_h, bx = homogeneous(p), tick.kin_image.bx
        Y1_qd = Y1_times_qdot(
            tick.K, law.p, tick.e_v, kin.J_v @ tick.qd, kin.J_w @ tick.qd, law.eta1, law.eta2
        )
        Y2_Kpe = Y2_times(kin.bx, law.pdot_er, law.eta1)
        return cls(Phi(tick.K, p_h, bx), regressor_y(tick.K, p_h, bx, tick.d34), Y1_qd, Y2_Kpe)


@dataclass(frozen=True, slots=True)
class TagCorners:
    """The tag's four measured corners (4, 2), their base points from the controller's
    kinematics at the image (4, 3) and the intrinsics K̂ the pixels are in."""

    pixels: np.ndarray
    points_base: np.ndarray
    K: np.ndarray

    @classmethod
    def provide(cls, tick: Tick) -> TagCorners:
        return cls(tick.pixels, tick.kin_image.corners(tick.P_tag), tick.K)


T = TypeVar("T")


class Data:
    """The data items of one tick, by class: ``data[QeRegressor]``."""

    __slots__ = ("_items",)

    def __init__(self, items: dict[type, object]):
        self._items = items

    def __getitem__(self, cls: type[T]) -> T:
        return cast(T, self._items[cls])

    @classmethod
    def provide(cls, items: tuple[type, ...], tick: Tick) -> Data:
        return cls({item: item.provide(tick) for item in items})  # type: ignore[attr-defined]


class WindowedEstimator:
    """θ̂ with an Euler step of ``theta_dot`` at the control period; Ψ_e frozen at T_e
    (``window: at_t_e``, the paper) or when λ_min(Ψ_e) first reaches σ (``excitation``,
    Definition 1), or at ``window_timeout_s``. ``scale_recovery``: ``scale_delay_s`` after the
    freeze, divide θ̂ and d34 by the scale of R̂ (its singular values must be 1), fixing the
    d34 scale ambiguity of (8)."""

    data: ClassVar[tuple[type, ...]] = (QeRegressor,)  # what theta_dot reads (QeRegressor first)

    def __init__(self, cfg: WindowOptions, theta0: np.ndarray, d34: float, dt: float):
        self.theta_hat = np.array(theta0, float)
        self.d34 = float(d34)
        self.rho, self.dt = cfg.rho, dt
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

    def theta_dot(self, t: float, data: Data, xi: np.ndarray) -> np.ndarray | None:
        """θ̂̇ at this tick (None: θ̂ does not move). The one method a kind must supply."""
        raise NotImplementedError

    def learnt_camera(self):
        """The camera and arm model this kind has learnt beyond D (``project``, ``corners_seen``
        and ``corners_now``, as kind bundle's state), or None: K̂, its lens model and the
        nominal arm and tag."""
        return None

    def learnt_nuisances(self) -> tuple[tuple[str, ...], np.ndarray] | None:
        """(the nuisance blocks of nuisance.py, in order; their values ν̂) this kind has
        learnt, or None."""
        return None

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
        if not (self.scale_recovery and w.t_frozen is not None):
            return
        if t < w.t_frozen + self.scale_delay:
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

    def step(self, t: float, data: Data) -> np.ndarray:
        """Add Q_e's regressor to Ψ_e, then one Euler step of ``theta_dot``. Returns the ξ used."""
        qe = data[QeRegressor]
        was_frozen = self.window.frozen
        if not was_frozen and self.window.add(t, *self.filter(qe.Phi, qe.y)):
            self._Psi_rho_inv, lam = regularized_inverse(self.window.Psi, self.rho)
            self._lam_min = float(lam[0])
            self._maybe_freeze(t)
        if self.window.frozen and not was_frozen and self.window_mode == "at_t_e":
            why = f"T_e reached, λ_min(Ψ_e) = {self._lam_min:.4g}"
            self.events.append((t, "learning_window_frozen", why))
        self._maybe_recover_scale(t)
        xi = self.xi()
        theta_dot = self.theta_dot(t, data, xi)
        if theta_dot is not None:
            self.theta_hat = self.theta_hat + self.dt * theta_dot
        return xi

"""The time-series panels of a run (the paper's Fig. 4 and the learning signals): their series,
named with the paper's symbols and units, and the values of each from the logged ticks. Shared by
the Rerun view (rerun_view.py) and the MCAP's ``/plots/<panel>`` channels (mcap_log.py).

Norms that span decades (‖ε_p‖, ‖θ̃‖/‖θ‖) are given as log₁₀ (Rerun's plots have no log axis).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Corner = Literal["LeftBottom", "LeftTop", "RightBottom", "RightTop"]  # a legend's


@dataclass(frozen=True)
class Panel:
    key: str
    title: str
    series: tuple[tuple[str, str], ...]  # (entity leaf, legend name with unit)
    legend: Corner = "RightTop"  # where it covers least, before legend.py places it


def _theta(i: int) -> tuple[str, str]:
    unit = " (m)" if i in (4, 8) else ""  # θ_4, θ_8 are d14, d24: translations
    return f"theta_{i}", f"θ̃_{i}{unit}"


TABS: dict[str, list[Panel]] = {
    "tracking, Fig. 4 (a)–(d)": [
        Panel(
            "pixels",
            "(a) Q_e in the image (px)",
            (
                ("u", "u (px)"),
                ("v", "v (px)"),
                ("desired_u", "u_d (px)"),
                ("desired_v", "v_d (px)"),
            ),
            "RightBottom",
        ),
        Panel("pixel_error", "(b) e_v1, e_v2 (px)", (("e_v1", "e_v1 (px)"), ("e_v2", "e_v2 (px)"))),
        Panel("depth_ratio_error", "(c) |e_v3|", (("abs_e_v3", "|e_v3| = |ln α/α_d|"),)),
        Panel("rotation_error", "(d) ‖e_ω‖ (rad)", (("norm_e_w", "‖e_ω‖ (rad)"),)),
    ],
    "learning, Fig. 4 (e)–(h)": [
        Panel("theta_error_1_6", "(e) θ̃_1 … θ̃_6", tuple(_theta(i) for i in range(1, 7))),
        Panel("theta_error_7_11", "(f) θ̃_7 … θ̃_11", tuple(_theta(i) for i in range(7, 12))),
        Panel(
            "depth",
            "(g) depth of Q_e (m)",
            (("z_hat", "ẑ (m)"), ("z", "z, true (m)"), ("desired_z", "z_d (m)")),
            "RightBottom",
        ),
        Panel("torque", "(h) τ (N·m)", tuple((f"tau_{i}", f"τ_{i} (N·m)") for i in range(1, 8))),
    ],
    "convergence": [
        Panel(
            "theta_rel_error",
            "log₁₀ ‖θ̃‖/‖θ‖",
            (("log10_theta_rel_error", "log₁₀ ‖θ̃‖/‖θ‖"),),
        ),
        Panel(
            "prediction_error",
            "log₁₀ ‖ε_p‖ (9): with θ̂ and with the calibrated θ̂_r",
            (("log10_eps_p", "log₁₀ ‖ε_p‖, θ̂"), ("log10_eps_p_ref", "log₁₀ ‖ε_p‖, θ̂_r")),
        ),
        Panel("excitation", "λ_min(Ψ_e)", (("psi_min_eig", "λ_min(Ψ_e)"),), "LeftTop"),
    ],
}
PANELS: dict[str, Panel] = {p.key: p for panels in TABS.values() for p in panels}


# the tick and truth fields plot_values reads
PLOT_TICK_FIELDS: tuple[str, ...] = ("theta_hat", "p", "p_d", "e_v", "e_w", "z_hat", "z_d")
PLOT_TICK_FIELDS += ("psi_min_eig", "eps_p", "eps_p_ref", "tau")
PLOT_TRUTH_FIELDS = ("theta", "z")


def plot_values(tk: dict[str, np.ndarray], gt: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """entity → values of every series of rerun_view.PANELS, from the tick and truth columns."""
    err = tk["theta_hat"] - gt["theta"]
    rel = np.linalg.norm(err, axis=1) / np.linalg.norm(gt["theta"], axis=1)
    tiny = 1e-300  # log₁₀ of an exact 0 (noise-free ε_p) is −300, not −inf

    def log10(x):
        return np.log10(np.maximum(x, tiny))

    v = {
        "pixels/u": tk["p"][:, 0],
        "pixels/v": tk["p"][:, 1],
        "pixels/desired_u": tk["p_d"][:, 0],
        "pixels/desired_v": tk["p_d"][:, 1],
        "pixel_error/e_v1": tk["e_v"][:, 0],
        "pixel_error/e_v2": tk["e_v"][:, 1],
        "depth_ratio_error/abs_e_v3": np.abs(tk["e_v"][:, 2]),
        "rotation_error/norm_e_w": np.linalg.norm(tk["e_w"], axis=1),
        "depth/z_hat": tk["z_hat"],
        "depth/z": gt["z"],
        "depth/desired_z": tk["z_d"],
        "excitation/psi_min_eig": tk["psi_min_eig"],
        "prediction_error/log10_eps_p": log10(np.linalg.norm(tk["eps_p"], axis=1)),
        "prediction_error/log10_eps_p_ref": log10(np.linalg.norm(tk["eps_p_ref"], axis=1)),
        "theta_rel_error/log10_theta_rel_error": log10(rel),
    }
    for i in range(11):
        v[f"theta_error_{'1_6' if i < 6 else '7_11'}/theta_{i + 1}"] = err[:, i]
    for i in range(tk["tau"].shape[1]):
        v[f"torque/tau_{i + 1}"] = tk["tau"][:, i]
    return {f"plots/{k}": x for k, x in v.items()}

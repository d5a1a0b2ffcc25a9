"""The log's own channels and their fields: one message per control tick per channel.

Each field is a number or a flat array of numbers (its length here, 0 for a scalar); the
protobuf types written into the MCAP are generated from these tables (protobuf_schema.py).
"""

from __future__ import annotations

from clhbvs.recording import topics

# field name → (length or 0 for a scalar, description)
TICK_FIELDS: dict[str, tuple[int, str]] = {
    "t": (0, "sim time (s)"),
    "q": (7, "joint positions (rad)"),
    "qd": (7, "joint velocities (rad/s)"),
    "qd_c": (7, "commanded joint velocities q̇_c of (25), after limits (rad/s)"),
    "tau": (7, "joint torques applied in the last physics step (N·m)"),
    "p": (8, "measured pixels of Q_1..Q_4, (u, v) interleaved (px)"),
    "p_d": (8, "desired pixels of Q_1..Q_4 (px)"),
    "e_v": (3, "extended translation error (18): px, px, 1"),
    "e_w": (3, "rotation error (13) (rad)"),
    "vartheta": (3, "angle-axis of R̃ (14) (rad)"),
    "vartheta_d": (3, "angle-axis of R̃_d (rad)"),
    "alpha": (0, "depth ratio α = z_r / z"),
    "alpha_d": (0, "desired depth ratio α_d"),
    "z_hat": (0, "estimated depth ẑ of Q_e (m)"),
    "z_d": (0, "desired depth z_d of Q_e (m)"),
    "theta_hat": (11, "estimate θ̂"),
    "d34_hat": (0, "d34 used with θ̂ (changes only with estimator.scale_recovery)"),
    "xi": (11, "generalised prediction error ξ (32)"),
    "psi_min_eig": (0, "λ_min(Ψ_e)"),
    "window_frozen": (0, "1 once Ψ_e is frozen at T_e, else 0"),
    "eps_p": (3, "prediction error ε_p with θ̂"),
    "eps_p_ref": (3, "prediction error ε_p with the calibrated reference θ̂_r"),
    "jp_cond": (0, "condition number of the row-scaled Ĵ_p"),
    "target_visible": (
        0,
        "1 when the features were measured this tick; 0 while the target is "
        "lost (measured fields then repeat the last valid values)",
    ),
    "t_exposure": (0, "sim time the image of this tick was exposed (t − camera.latency_s) (s)"),
}

# every event kind the loop and the estimators emit (a test runs them all against this table)
EVENT_KINDS: dict[str, str] = {
    "target_lost": "the features are not measured (detail: why)",
    "target_reacquired": "measured again (detail: for how long they were lost)",
    "joint_limit": "a joint is at its position limit (detail: which); _cleared when none is",
    "joint_limit_cleared": "no joint at its limit any more",
    "ill_conditioned_jacobian": "cond(Ĵ_p) above 1e4 (detail: the value)",
    "ill_conditioned_jacobian_cleared": "cond(Ĵ_p) back below 1e4",
    "learning_window_frozen": "Ψ_e frozen (detail: T_e reached, λ_min ≥ σ, or timeout)",
    "learning_restarted": "Ψ_e emptied, learning again (detail: why, e.g. ε_p rose)",
    "scale_recovered": "θ̂ and d34 rescaled by the scale of R̂ (detail: the factor)",
    "camera_bumped": "the camera's pose changed (detail: rotation, translation)",
    "estimate_diverged": "the divergence guard stopped the run (detail: when, ‖θ̂‖)",
    "ml_started": "estimator.kind ml: the maximum-likelihood pose started from the DLT",
    "bundle_started": "estimator.kind bundle: the nuisances started being learnt with the pose",
}

EVENT_FIELDS = {
    "t": "sim time (s)",
    "event": "one of: " + ", ".join(EVENT_KINDS),
    "detail": "why, or for how long",
}

TRUTH_FIELDS: dict[str, tuple[int, str]] = {
    "t": (0, "sim time (s)"),
    "theta": (11, "true θ"),
    "d34": (0, "true d34"),
    "z": (0, "true depth of Q_e at the tick (m)"),
    "p_true": (
        8,
        "noise-free pixels of Q_1..Q_4 in the image the tick used (at its exposure), as the "
        "controller reads them (undistorted with K̂) (px)",
    ),
    "x_base": (3, "position of Q_e in {B} (m)"),
    "x_d_base": (3, "desired position of Q_e in {B} (m)"),
    "vartheta_true": (3, "angle-axis of the true R̃ = R R_rᵀ, the tag against the reference (rad)"),
    "corners_base": (12, "Q_1..Q_4 in {B} where the tick's image saw them (at its exposure) (m)"),
}

TOPICS = {topics.TICK: TICK_FIELDS, topics.GROUND_TRUTH: TRUTH_FIELDS}

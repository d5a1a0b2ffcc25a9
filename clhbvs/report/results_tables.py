"""The docs' generated results tables: each sweep table's rows (values of its axes) and columns
(a metric of metrics.json, a statistic over a row's runs); the run, study and bench tables are
in their own modules, table_kinds.py defines the kinds, results.py renders them."""

from __future__ import annotations

from clhbvs.report.bench_tables import BENCH_TABLES
from clhbvs.report.run_tables import RUN_TABLES
from clhbvs.report.study_tables import STUDY_TABLES
from clhbvs.report.sweep_costs import COST_TABLES
from clhbvs.report.table_kinds import AnyTable, Col, KeyedTable, Table

THETA = Col("final ‖θ̃‖/‖θ‖", "theta_rel_error_final", "%")
D34 = Col("\\|d̂34 − d34\\|", "d34_error_final_m", "mm", "abs")
ZHAT = Col("max \\|ẑ − z\\|", "depth_estimation_error_max_steady_m", "mm")
VS_REF = Col("‖θ̂ − θ̂_r‖/‖θ̂_r‖", "theta_rel_error_vs_reference_final", "%", iqr=False)
PIX = Col("pixel RMS", "pixel_error_rms_steady", "px", iqr=False)
PIX_TRUE = Col("true pixel RMS", "pixel_error_true_rms_steady", "px", iqr=False)
EW = Col("mean ‖e_ω‖", "rotation_error_mean_steady", "rad", iqr=False)
EW_TRUE = Col("true mean ‖e_ω‖", "rotation_error_true_mean_steady", "rad", iqr=False)
ZD = Col("max \\|z − z_d\\|", "depth_tracking_error_max_steady_m", "mm", iqr=False)
NOISE = Col("corner error RMS", "pixel_noise_std_measured", "px", iqr=False)
XD = Col("max ‖x − x_d‖ in {B}", "base_path_error_max_steady_m", "mm", iqr=False)
EFF = Col("θ efficiency", "theta_error_over_bound", stat="rms")  # against its own data's bound
_DESIGNED = "information-designed.yaml"
_CALIBRATED = "calibrated (ViSP-style, the synthetic 1°/2 cm D̂_r)"
PAPER_ROW = ("the paper (real robot), CL-HBVS", "—", "4.88 %", "≈ 0.4 px", "—", "≈ 0.1 rad")

_WAYS = ("as a lab knows", "as a lab knows, 30 frames", "exact reference image",
         "path facing the true camera", "idealised")  # fmt: skip
_REFERENCE_COLS = (
    THETA,
    Col("true mean ‖e_ω‖", "rotation_error_true_mean_steady", "rad"),
    Col("max \\|z − z_d\\|", "depth_tracking_error_max_steady_m", "mm"),
    Col("max ‖x − x_d‖ in {B}", "base_path_error_max_steady_m", "mm"),
)


def _by_noise(levels: tuple[str, ...]) -> tuple[Col, ...]:
    """Final ‖θ̃‖/‖θ‖ at each pixel-noise level of the sweep, its efficiency in parentheses."""
    return tuple(
        Col(
            f"{float(v):g} px",
            THETA.metric,
            "%",
            take=(("camera.pixel_noise_std_px", v),),
            paren="theta_error_over_bound",
        )
        for v in levels
    )


_BEYOND_COLS = (
    THETA,
    Col("max \\|ẑ − z\\|, t ≥ 30 s", "depth_estimation_error_max_after_30s_m", "mm"),
    Col("pixel RMS, t ≥ 30 s", "pixel_error_rms_after_30s", "px", iqr=False),
)
_FIXED = (("estimator.kind", "fixed"),)  # the calibrated baseline's runs of the same case
_LAB_EFFECTS = (
    ("ideal", "ideal (paper.yaml, p_d through the truth)"),
    ("+ D̂_r desired", "+ D̂_r desired"),
    ("+ latency", "+ 50 ms latency"),
    ("(latency, untimed images)", "(detour: latency, images untimed)"),
    ("+ lens, K error", "+ lens, K̂ error"),
    ("+ Panda interface, joint noise and offsets", "+ Panda interface, joint noise and offsets"),
    ("+ q̇ differenced", "+ q̇ differenced"),
    ("+ link errors", "+ link errors (0.2 mm)"),
    ("+ tag size and mount", "+ tag size and mount"),
    ("+ camera clock", "+ camera clock (2 ms, 20 ppm)"),
    ("+ rolling shutter", "+ rolling shutter (20 ms)"),
    ("+ D̂_r by the calibration procedure", "+ D̂_r by the calibration procedure = `lab.yaml`"),
)
_LAB_RENDERED_EFFECTS = (
    ("lab.yaml without the effects below", "without the five effects below"),
    ("+ q̇ differenced", "+ q̇ differenced"),
    ("+ link errors", "+ link errors (0.2 mm)"),
    ("+ tag size and mount", "+ tag size and mount (0.2 mm; 0.5 mm, 0.3°)"),
    ("+ camera clock", "+ camera clock (2 ms, 20 ppm)"),
    ("+ rolling shutter", "+ rolling shutter (20 ms) = rendered `lab.yaml`"),
)

TABLES: tuple[AnyTable, ...] = (
    Table(
        "lab-designed",
        "configs/sweeps/lab-designed.yaml",
        ("case",),
        (
            (("kind bundle",), "**kind bundle**"),
            (("calibrated",), "the procedure calibration"),
        ),
        (
            THETA,
            D34,
            ZHAT,
            Col("max \\|z − z_d\\|", "depth_tracking_error_max_steady_m", "mm"),
            Col("θ efficiency", "theta_error_over_nuisance_bound", stat="rms"),
            Col("d34 efficiency", "d34_error_over_nuisance_bound", stat="rms"),
        ),
        first="method on `lab-designed.yaml`",
    ),
    Table(
        "monte-carlo",
        "configs/sweeps/monte-carlo.yaml",
        ("camera.pixel_noise_std_px",),
        tuple(((f"{v}",), f"{v:g} px") for v in (0.0, 0.5, 1.0)),
        (
            Col(
                "success: ‖θ̃‖/‖θ‖ < 1 % at 100 s", "theta_rel_error_final", stat="share", below=0.01
            ),
            THETA,
            Col("time to < 1 % (s)", "theta_convergence_time_s", stat="reached"),
        ),
        first="pixel noise",
    ),
    Table(
        "noise-free",
        "configs/sweeps/noise-free.yaml",
        ("case",),
        (
            (("nothing more",), "nothing more"),
            (("d34 5 % off",), "`--set estimator.d34_scale=1.05`"),
            (("gradient",), "`--set estimator.kind=gradient`"),
        ),
        (
            Col(THETA.header, THETA.metric, "%", iqr=False),
            Col("time to < 1 % (s)", "theta_convergence_time_s", iqr=False),
            PIX,
            EW,
            ZD,
            Col(ZHAT.header, ZHAT.metric, "mm", iqr=False),
        ),
        first="`noise-free.yaml`, + what",
    ),
    *(
        Table(
            name,
            f"configs/sweeps/{name}.yaml",
            ("camera.pixel_noise_std_px",),
            tuple(((f"{v}",), f"{v:g} px") for v in (0.0, 0.25, 0.5, 1.0, 2.0)),
            (
                Col("success (< 1 % at 100 s)", THETA.metric, stat="share", below=0.01),
                THETA,
                Col("its CRLB", "theta_crlb_rel", "%", iqr=False),
                EFF,
                Col("time to < 1 % (s)", "theta_convergence_time_s", stat="reached"),
            ),
            first="pixel noise",
        )
        for name in ("information", "information-designed")
    ),
    *(
        Table(
            f"reference-knowledge{suffix}",
            f"configs/sweeps/reference-knowledge{suffix}.yaml",
            ("case",),
            tuple(((way,), way) for way in _WAYS),
            _REFERENCE_COLS,
            first=f"{config}: reference image and path",
        )
        for suffix, config in (("", "paper.yaml"), ("-lab", "lab.yaml"))
    ),
    Table(
        "rendered",
        "configs/sweeps/rendered.yaml",
        ("case",),
        (
            (("ideal, 0.2 px noise",), "ideal, 0.2 px noise"),
            (("rendered, 2 grey levels",), "**rendered**, 2 grey levels"),
            (("rendered, true d34",), "rendered, `estimator.d34=truth`"),
        ),
        (THETA, VS_REF, PIX, PIX_TRUE, EW, EW_TRUE, ZD, ZHAT),
        first="camera",
    ),
    Table(
        "detectors",
        "configs/sweeps/detectors.yaml",
        ("case",),
        (
            (("clhbvs",), "ours (OpenCV ArUco + edge refinement)"),
            (("visp",), "ViSP 3.5 `vpDetectorAprilTag`"),
        ),
        (NOISE, THETA, VS_REF, PIX_TRUE, EW_TRUE, ZHAT),
        first="detector",
        needs="visp",
    ),
    Table(
        "lab-rendered",
        "configs/sweeps/lab-rendered.yaml",
        ("estimator.kind",),
        (
            (("composite",), "**CL-HBVS**"),
            (("fixed",), "calibrated (the lab's procedure)"),
        ),
        (THETA, ZHAT, PIX, EW, ZD, XD),
    ),
    Table(
        "gradient-gain",
        "configs/sweeps/gradient-gain.yaml",
        ("estimator.gamma",),
        tuple(
            (
                (g,),
                f"**γ = {g[:-2]}** (compare's)"
                if g == "50.0"
                else f"γ = {g.rstrip('0').rstrip('.')}",
            )
            for g in ("0.4", "2.0", "10.0", "50.0", "250.0")
        ),
        (
            THETA,
            ZHAT,
            PIX,
            Col("not diverged", "theta_rel_error_final", stat="share", below=1.0),
        ),
        first="gradient baseline's gain",
    ),
    Table(
        "desired-through",
        "configs/sweeps/desired-through.yaml",
        ("trajectory.desired_through", "estimator.kind"),
        tuple(
            ((through, kind), f"{where} · {method}")
            for through, where in (("reference", "p_d through D̂_r"), ("truth", "through the truth"))
            for kind, method in (
                ("composite", "CL-HBVS"),
                ("fixed", "calibrated"),
                ("gradient", "gradient"),
            )
        ),
        (THETA, VS_REF, PIX, PIX_TRUE, EW, EW_TRUE, ZD, ZHAT, XD),
        first="desired features, method",
        quoted=(PAPER_ROW + ("—", "≈ 2 cm", "< 2 cm", "—"),),
    ),
    Table(
        "paper-methods",
        "configs/sweeps/paper-seeds.yaml",
        ("estimator.kind",),
        (
            (("composite",), "CL-HBVS (`configs/paper.yaml`)"),
            (("fixed",), "calibrated (ViSP-style)"),
            (("gradient",), "adaptive HBVS (gradient, γ = 0.4)"),
        ),
        (THETA, D34, ZHAT, VS_REF, PIX),
        quoted=(("the paper (real robot), CL-HBVS", "—", "—", "< 2 cm", "4.88 %", "≈ 0.4 px"),),
    ),
    Table(
        "lab-methods",
        "configs/sweeps/lab-bundle.yaml",
        ("case",),
        (
            (("kind ml",), "kind ml (the pose alone)"),
            (("kind bundle",), "**kind bundle** (the pose, K, lens, joints, clock, tag)"),
            (("calibrated",), "the procedure calibration"),
        ),
        (
            THETA,
            D34,
            ZHAT,
            Col("θ efficiency", "theta_error_over_nuisance_bound", stat="rms"),
            Col("d34 efficiency", "d34_error_over_nuisance_bound", stat="rms"),
        ),
        first="method on `lab.yaml`",
    ),
    KeyedTable(
        "lab-bundle-nuisances",
        "configs/sweeps/lab-bundle.yaml",
        (("case", "kind bundle"),),
        (
            *((k, f"{k} (px)", 1.0) for k in ("f_x", "f_y", "c_x", "c_y")),
            ("k1", "k1", 1.0),
            ("k2", "k2", 1.0),
            *((f"q{j}", f"q{j} (mrad)", 1e3) for j in range(2, 8)),
        ),
        (
            ("the bound's std (median)", "nuisance_bound_std", "median"),
            ("RMS over runs of error / std", "nuisance_error_over_bound", "rms"),
        ),
    ),
    Table(
        "noise-floor",
        "configs/sweeps/noise-floor.yaml",
        ("case",),
        (
            (("measured pixels",), "measured (the paper)"),
            (("+ filtered once frozen",), "filtered once the window froze"),
            (("+ from the start",), "**filtered from the start**"),
        ),
        (
            THETA,
            EFF,
            Col("true pixel RMS", "pixel_error_true_rms_steady", "px"),
            Col("true mean ‖e_ω‖", "rotation_error_true_mean_steady", "rad"),
            Col("max \\|z − z_d\\|", "depth_tracking_error_max_steady_m", "mm"),
        ),
        first="the law's features (`noise-floor.yaml`, 1 px)",
    ),
    Table(
        "lab-noise-floor",
        "configs/sweeps/lab-noise-floor.yaml",
        ("case",),
        (
            (("paper's law",), "the paper's law"),
            (("paper's law, filtered",), "… filtered once frozen"),
            (("kind ml",), "kind ml"),
            (("kind ml, filtered",), "… filtered from the start"),
            (("kind bundle",), "kind bundle"),
            (("kind bundle, filtered",), "… filtered from the start"),
            (("kind bundle, filtered 3 s",), "… filtered, τ = 3 s"),
            (("calibrated",), "calibrated (fixed D̂_r)"),
            (("calibrated, filtered",), "… filtered from the start"),
        ),
        (
            THETA,
            Col("true pixel RMS, the tick's p_d", "pixel_error_true_rms_steady", "px", iqr=False),
            Col(
                "… the same instant's",
                "pixel_error_true_same_instant_rms_steady",
                "px",
                iqr=False,
            ),
            Col("p_d's 50-ms lead", "pixel_latency_lead_rms_steady", "px", iqr=False),
            EW_TRUE,
            ZD,
            XD,
        ),
        first="method on `lab.yaml`",
    ),
    Table(
        "lab-effects",
        "configs/sweeps/lab-effects.yaml",
        ("case", "estimator.kind"),
        tuple(((case, "composite"), label) for case, label in _LAB_EFFECTS),
        (
            THETA,
            EFF,
            PIX_TRUE,
            EW_TRUE,
            ZD,
            Col(ZHAT.header, ZHAT.metric, "mm", iqr=False),
            XD,
            Col("calibrated θ̂_r: ‖θ̃‖/‖θ‖", THETA.metric, "%", iqr=False, take=_FIXED),
            Col("… max \\|ẑ − z\\|", ZHAT.metric, "mm", iqr=False, take=_FIXED),
            Col(
                "gradient: ‖θ̃‖/‖θ‖",
                THETA.metric,
                "%",
                iqr=False,
                take=(("estimator.kind", "gradient"),),
            ),
        ),
        first="CL-HBVS, + effect",
    ),
    Table(
        "lab-rendered-effects",
        "configs/sweeps/lab-rendered-effects.yaml",
        ("case", "estimator.kind"),
        tuple(((case, "composite"), label) for case, label in _LAB_RENDERED_EFFECTS),
        (
            THETA,
            Col("its efficiency", "theta_error_over_bound", stat="rms"),
            ZHAT,
            Col("calibrated θ̂_r ‖θ̃‖/‖θ‖", THETA.metric, "%", take=_FIXED),
        ),
        first="rendered `lab.yaml`, + effect",
    ),
    *(
        Table(
            name,
            f"configs/sweeps/{name}.yaml",
            ("case",),
            (
                (("paper, raw",), "the paper's law, raw (`regressor_filter_s: 0`)"),
                (("paper, filtered",), f"the paper's law, filtered{law}"),
                (("ml, Q_e only",), "kind ml, Q_e's pixels only"),
                (("ml, four corners",), "kind ml, the four corners"),
                (("calibrated",), _CALIBRATED),
            ),
            _by_noise(("0.0", "0.25", "0.5", "1.0", "2.0")),
            first=first,
            bare=(_CALIBRATED,),
        )
        for name, first, law in (
            ("information-methods", "method (5 draws a noise level)", " (paper.yaml)"),
            ("information-methods-designed", f"method on `{_DESIGNED}` (5 draws a level)", ""),
        )
    ),
    Table(
        "designed",
        "configs/sweeps/designed.yaml",
        ("case",),
        (
            (("paper, filtered",), "the paper's law, filtered"),
            (("ml, four corners",), "kind ml, four corners"),
        ),
        _by_noise(("0.25", "0.5", "1.0")),
        first="method on `paper-designed.yaml`",
    ),
    Table(
        "lab-information",
        "configs/sweeps/lab-information.yaml",
        ("estimator.kind",),
        (
            (("composite",), "the paper's law"),
            (("ml",), "kind ml"),
            (("fixed",), "the procedure calibration (fixed)"),
        ),
        _by_noise(("0.2", "0.5", "1.0", "2.0")),
        first="method on `lab.yaml` (5 seeds a noise level)",
        bare=("the procedure calibration (fixed)",),
    ),
    *(
        Table(
            f"beyond-{name}",
            f"configs/sweeps/beyond/{name}.yaml",
            (axis,),
            rows,
            _BEYOND_COLS,
            first=f"`{name}.yaml`",
        )
        for name, axis, rows in (
            (
                "late-excitation",
                "estimator.window",
                ((("at_t_e",), "paper (fixed T_e)"), (("excitation",), "+ excitation window")),
            ),
            (
                "scale-recovery",
                "estimator.scale_recovery",
                ((("False",), "paper"), (("True",), "+ scale recovery")),
            ),
            (
                "camera-bump",
                "case",
                (
                    (("paper",), "paper"),
                    (
                        ("+ change detection + scale recovery",),
                        "+ change detection + scale recovery",
                    ),
                ),
            ),
        )
    ),
    *RUN_TABLES,
    *STUDY_TABLES,
    *BENCH_TABLES,
    *COST_TABLES,
)

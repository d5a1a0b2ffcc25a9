"""The docs' tables of ViSP against ours (docs/visp.md), laid out from the JSON that
``python -m clhbvs.report.visp_study`` prints (kept as docs/results/visp-calibration.json and
visp-detector.json; ``clhbvs results --studies`` reruns the studies, which need `make visp`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from clhbvs.report.table_kinds import StudyTable

_VISP = "python -m clhbvs.report.visp_study"
_KEYS = ("rotation_error_deg", "translation_error_mm", "d34_error_mm")
_DIFF = ("rotation_deg", "translation_mm", "d34_mm")
_UNIT = ("°", " mm", " mm")


def _g(x: float) -> str:
    """3 significant digits, a minus sign."""
    return f"{x:#.3g}".rstrip(".").replace("-", "−")


def _ms(x: float) -> str:
    return f"{x:.1f}" if x < 10 else f"{x:.0f}"


def _range(v: list[float], unit: str) -> str:
    return f"{_g(float(np.median(v)))}{unit} [{_g(min(v))}, {_g(max(v))}]"


def _rms(v) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def _calibration(data: dict) -> list[str]:
    runs = data["runs"]
    head = "| D̂_r against the truth | rotation | translation | d34 | reprojection RMS |"
    lines = [head, "|---|---|---|---|---|"]
    for who, label in (
        ("ours", "ours (PnP, OpenCV Shah, bundle adjustment)"),
        ("visp", "ViSP 3.5 (vpPose, vpHandEyeCalibration)"),
    ):
        cells = [_range([r[who][k] for r in runs], u) for k, u in zip(_KEYS, _UNIT)]
        reproj = _g(float(np.median([r["reprojection_rms_px"][who] for r in runs])))
        lines.append(f"| {label}: median [min, max] | " + " | ".join(cells) + f" | {reproj} px |")
    both = [
        f"{_g(_rms([r['ours'][k] for r in runs]))}{'°' if u == '°' else ''} / "
        f"{_g(_rms([r['visp'][k] for r in runs]))}{u}"
        for k, u in zip(_KEYS, _UNIT)
    ]
    lines.append("| RMS over the seeds: ours / ViSP | " + " | ".join(both) + " | |")
    return lines


def _difference(data: dict) -> list[str]:
    diffs = [r["ours_minus_visp"] for r in data["runs"]]
    so, sv = data["spread_ours"], data["spread_visp"]
    lines = [
        "| ours − ViSP, the same images | rotation | translation | d34 |",
        "|---|---|---|---|",
        "| median \\|difference\\| over the seeds | "
        + " | ".join(
            f"{_g(float(np.median([abs(d[k]) for d in diffs])))}{u}" for k, u in zip(_DIFF, _UNIT)
        )
        + " |",
        "| RMS of the difference | "
        + " | ".join(f"{_g(data['difference_rms'][k])}{u}" for k, u in zip(_DIFF, _UNIT))
        + " |",
        "| each one's spread over the seeds (RMS from its mean): ours / ViSP | "
        + " | ".join(
            f"{_g(so[k])}{'°' if u == '°' else ''} / {_g(sv[k])}{u}" for k, u in zip(_DIFF, _UNIT)
        )
        + " |",
    ]
    return lines


def _detector(data: dict) -> list[str]:
    n = data["frames"]
    o, v = data["ours"], data["visp"]
    return [
        "| | detected | corner RMS against the truth | time a frame (median) |",
        "|---|---|---|---|",
        f"| ours (OpenCV ArUco + edge refinement) | {o['detected']} / {n} | "
        f"{_g(o['corner_rms_px'])} px | {_ms(o['frame_ms_median'])} ms |",
        f"| ViSP 3.5 `vpDetectorAprilTag` (36h11, its defaults) | {v['detected']} / {n} | "
        f"{_g(v['corner_rms_px'])} px | {_ms(v['frame_ms_median'])} ms (with its pose) |",
    ]


def _visp(*args: str) -> tuple[str, Callable[[dict], str], Callable[[], dict]]:
    """(the command, its note, its rerun) of ``python -m clhbvs.report.visp_study ARGS``."""
    command = " ".join([_VISP, *args])

    def note(data: dict) -> str:
        study = "visp-" + args[0]
        return (
            f"*`{command}` prints the study (kept as docs/results/{study}.json; needs "
            "`make visp`); `clhbvs results --studies` reruns it and rewrites the table.*"
        )

    def rerun() -> dict:
        from clhbvs.report import visp_study  # ViSP's bindings: only to rerun it

        return visp_study.run(list(args))

    return command, note, rerun


_CAL, _DET = _visp("calibration", "--seeds", "7"), _visp("detector", "--frames", "200")
STUDY_TABLES = (
    StudyTable("visp-calibration", "visp-calibration", _CAL[0], _calibration, *_CAL[1:], "visp"),
    StudyTable(
        "visp-calibration-difference", "visp-calibration", _CAL[0], _difference, *_CAL[1:], "visp"
    ),
    StudyTable("visp-detector", "visp-detector", _DET[0], _detector, *_DET[1:], "visp"),
)


def render_study(table: StudyTable, data: dict) -> str:
    """The table's Markdown from its study's JSON, with what regenerates it."""
    return "\n".join([*table.layout(data), "", table.note(data)]) + "\n"

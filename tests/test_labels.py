"""Swept config paths as a figure's reader reads them."""

import pytest

from clhbvs.report.labels import field_label, value_label


@pytest.mark.parametrize(
    "path, value, label, axis",
    [
        ("camera.pixel_noise_std_px", "0.5", "pixel noise std 0.5 px", "pixel noise std (px)"),
        ("estimator.kind", '"ml"', "estimator: ml", "estimator"),
        ("case", '"kind bundle"', "kind bundle", "case"),
        ("seed", "3", "seed 3", "seed"),
        ("estimator.t_e_s", "25.0", "t e 25 s", "t e (s)"),
        ("camera.bump.rotation_deg", "[0, 1, 0]", "rotation [0, 1, 0] °", "rotation (°)"),
    ],
)
def test_a_swept_value_reads_with_its_name_and_unit(path, value, label, axis):
    assert value_label(path, value) == label and field_label(path) == axis


def test_a_tick_label_is_the_value_alone():
    assert value_label("camera.pixel_noise_std_px", "0.5", short=True) == "0.5"
    assert value_label("estimator.kind", '"ml"', short=True) == "ml"

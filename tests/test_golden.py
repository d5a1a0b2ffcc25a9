"""Today's signals stay today's: the paper experiment (5 s; desired features, the path's
orientation and the reference image from the truth; every effect added later off) against
the signals recorded by commit ae52dcc, the code before issues 12 and 13
(tests/data/paper-5s-ae52dcc.npz, made by that commit's run_experiment)."""

import numpy as np
from conftest import ROOT, paper_dict, simulate

from clhbvs.config_io import build_config
from clhbvs.recording.records import GroundTruth, TickRecord
from clhbvs.recording.sink import MemorySink

GOLDEN = ROOT / "tests" / "data" / "paper-5s-ae52dcc.npz"
# Bit-identical on the machine that recorded it; on another CPU, OpenBLAS picks other kernels
# (another order of summation) and the closed loop carries that round-off along: measured on a
# second machine ≤ 2e-10 of each signal's largest magnitude over the 5 s. The bound admits 5×
# that. Ψ's smallest eigenvalue is known only to ε‖Ψ‖ (Weyl): with cond(Ψ) ≈ 1e10 early on its
# relative round-off reaches 3e-5 (measured), so it is compared to 3e-4 of its largest value.
REL_TO_SCALE = 1e-9
REL_TO_SCALE_OF = {"tick.psi_min_eig": 3e-4}


def test_paper_signals_match_the_recording_of_ae52dcc():
    d = paper_dict()
    d["duration_s"] = 5.0
    # the behaviour of then: the truth made p_d, oriented the path, and the reference image
    d["trajectory"].update(
        desired_through="truth", orientation_from="truth", reference_image="exact"
    )
    sink = MemorySink()
    assert simulate(build_config(d, "golden"), sink)[0].status == "completed"
    golden = np.load(GOLDEN)
    for key in golden.files:
        kind, name = key.split(".")
        recs = sink.of(TickRecord if kind == "tick" else GroundTruth)
        got = np.array([getattr(r, name) for r in recs], float)
        scale = float(np.max(np.abs(golden[key]), initial=0.0))
        atol = REL_TO_SCALE_OF.get(key, REL_TO_SCALE) * scale
        np.testing.assert_allclose(got, golden[key], rtol=0.0, atol=atol, err_msg=key)
    assert len(golden.files) == 31  # every field of both records was recorded
    assert not sink.events  # none in the first 5 s

"""What an estimator learnt beyond D, and the world's values of it in the same parametrisation.

A kind that learns nuisances (kind bundle) leaves its final ν̂ in the log's ``learnt`` metadata
record, beside the world's values the true ν is derived from (the true K and lens, the lab's lens
estimate, the joints' zero offsets); metrics.json sets ν̂ − ν against the nuisance bound's
marginal. The record exists only for such a kind, so other logs do not change.

The true ν, as the estimator's model states it (nuisance.py: the raw pixel p = K' d(x_n),
K' = K̂ + δK, d the lab's lens estimate with k1, k2 moved by ν's, and q_true = q_read + δq):

* intrinsics: δK = K − K̂ (f_x, f_y, c_x, c_y);
* distortion: the lab's error in k1, k2 (k − k̂); with these the model's raw pixels are the
  lens's exactly, but for the lab's errors in p1, p2 and k3, which the model does not learn;
* joints 2–7: minus the encoders' zero offsets.
"""

from __future__ import annotations

import json

import numpy as np

from clhbvs.nuisance import BLOCKS

# the nuisances whose true value is derived here, and their parameters' names
LABELS: dict[str, tuple[str, ...]] = {
    "intrinsics": ("f_x", "f_y", "c_x", "c_y"),
    "distortion": ("k1", "k2"),
    "joints": tuple(f"q{j}" for j in range(2, 8)),
}


def learnt_record(est, world, lab) -> dict[str, str] | None:
    """The log's ``learnt`` record of estimator ``est`` at the end of a run (None: it learns
    nothing beyond D)."""
    learnt = est.learnt_nuisances()
    if learnt is None:
        return None
    blocks, nu = learnt
    return {
        "blocks": json.dumps(list(blocks)),
        "estimate": json.dumps(np.asarray(nu, float).tolist()),
        "K_true": json.dumps(np.asarray(world.K, float).tolist()),
        "dist_true": json.dumps([float(d) for d in world.dist]),
        "dist_hat": json.dumps([float(d) for d in lab.intrinsics.dist]),
        "joint_offsets_true": json.dumps(np.asarray(world.joint_offsets, float).tolist()),
    }


def true_nuisances(record: dict[str, str], K_hat: np.ndarray) -> np.ndarray:
    """The true ν in the order of the record's blocks, NaN where not derived (LABELS' blocks
    only)."""
    blocks = json.loads(record["blocks"])
    K = np.array(json.loads(record["K_true"]), float)
    dist, dist_hat = json.loads(record["dist_true"]), json.loads(record["dist_hat"])
    known = {
        "intrinsics": np.r_[K[0, 0] - K_hat[0, 0], K[1, 1] - K_hat[1, 1], K[:2, 2] - K_hat[:2, 2]],
        "distortion": np.subtract(dist[:2], dist_hat[:2]),
        "joints": -np.array(json.loads(record["joint_offsets_true"]), float)[1:7],
    }
    return np.concatenate([known.get(b, np.full(BLOCKS[b], np.nan)) for b in blocks])

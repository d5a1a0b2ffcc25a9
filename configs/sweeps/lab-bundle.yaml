# Learning what the lab calibrated offline: configs/lab.yaml (0.2 px, every lab effect) with
# kind ml (the pose only), kind bundle (the pose with K, k1 k2, joints 2–7, the clock's offset
# and drift, the readout time, the tag's mount and size) and the procedure calibration, on 20
# labs: each draw is a run seed (the world: noise, joint offsets, links, tag) and a calibration
# seed (K̂'s errors, the procedure's poses and images), so the calibrated baseline is a
# distribution too; 60 runs of 100 s.
#   clhbvs sweep configs/sweeps/lab-bundle.yaml --workers 2
base: ../lab.yaml
name: lab-bundle
seed: 0
cases:
  kind ml: [estimator.kind=ml]
  kind bundle: [estimator.kind=bundle]
  calibrated: [estimator.kind=fixed]
random:
  n: 20
  draws:
    seed: {kind: integer, low: 0, high: 1000000}
    calibration.seed: {kind: integer, low: 0, high: 1000000}

# Learning what the lab calibrated offline: configs/lab.yaml (0.2 px, every lab effect) with
# kind ml (the pose only), kind bundle (the pose with K, k1 k2, joints 2–7, the clock's offset
# and drift, the readout time, the tag's mount and size) and the procedure calibration, 20 seeds
# = 60 runs of 100 s.
#   clhbvs sweep configs/sweeps/lab-bundle.yaml --workers 2
base: ../lab.yaml
name: lab-bundle
cases:
  kind ml: [estimator.kind=ml]
  kind bundle: [estimator.kind=bundle]
  calibrated: [estimator.kind=fixed]
grid:
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]

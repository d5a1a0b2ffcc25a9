# Tracking at the lab's own noise: configs/lab.yaml (0.2 px and every lab effect) for the
# paper's law, kind ml and the calibrated baseline, each with the law on measured and on
# filtered features (controller.feature_filter_s = 30 s: once the paper's window froze; from the
# start for kind ml and the fixed estimate), 5 seeds = 30 runs of 100 s.
#   clhbvs sweep configs/sweeps/lab-noise-floor.yaml --workers 2
base: ../lab.yaml
name: lab-noise-floor
cases:
  paper's law: []
  paper's law, filtered: [controller.feature_filter_s=30.0]
  kind ml: [estimator.kind=ml]
  kind ml, filtered: [estimator.kind=ml, controller.feature_filter_s=30.0,
                      controller.feature_filter_from=start]
  calibrated: [estimator.kind=fixed]
  calibrated, filtered: [estimator.kind=fixed, controller.feature_filter_s=30.0,
                         controller.feature_filter_from=start]
grid:
  seed: [0, 1, 2, 3, 4]

# Tracking at the lab's own noise: configs/lab.yaml (0.2 px and every lab effect) for the
# paper's law, kind ml, kind bundle and the calibrated baseline, each with the law on measured
# and on filtered features (controller.feature_filter_s = 30 s: once the paper's window froze;
# from the start for the others; kind bundle also at 3 s), 5 seeds = 45 runs of 100 s.
#   clhbvs sweep configs/sweeps/lab-noise-floor.yaml --workers 2
base: ../lab.yaml
name: lab-noise-floor
cases:
  paper's law: []
  paper's law, filtered: [controller.feature_filter_s=30.0]
  kind ml: [estimator.kind=ml]
  kind ml, filtered: [estimator.kind=ml, controller.feature_filter_s=30.0,
                      controller.feature_filter_from=start]
  kind bundle: [estimator.kind=bundle]
  kind bundle, filtered: [estimator.kind=bundle, controller.feature_filter_s=30.0,
                          controller.feature_filter_from=start]
  kind bundle, filtered 3 s: [estimator.kind=bundle, controller.feature_filter_s=3.0,
                              controller.feature_filter_from=start]
  calibrated: [estimator.kind=fixed]
  calibrated, filtered: [estimator.kind=fixed, controller.feature_filter_s=30.0,
                         controller.feature_filter_from=start]
grid:
  seed: [0, 1, 2, 3, 4]

# Tracking at the noise floor: configs/noise-floor.yaml (kind ml at 1 px) with the law on the
# measured pixels, on filtered features once the learning window froze, and from the start,
# over 20 seeds = 60 runs of 100 s.
#   clhbvs sweep configs/sweeps/noise-floor.yaml --workers 2
base: ../noise-floor.yaml
name: noise-floor
base_case: measured pixels
effects:  # in order, each with what switches it off (the last case is noise-floor.yaml itself)
  filtered once frozen: [controller.feature_filter_s=0.0]
  from the start: [controller.feature_filter_from=frozen]
grid:
  seed: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19]

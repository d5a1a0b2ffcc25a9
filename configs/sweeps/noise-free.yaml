# The paper experiment with nothing in the way — no pixel noise, the true d34, the reference
# image exact, the path and the desired features through the truth — and what one wrong number
# (d34 5 % off) or the gradient law does there: 3 runs of 100 s.
#   clhbvs sweep configs/sweeps/noise-free.yaml
base: ../paper.yaml
name: noise-free
set:
  - estimator.d34=truth
  - camera.pixel_noise_std_px=0
  - trajectory.desired_through=truth
  - trajectory.reference_image=exact
  - trajectory.orientation_from=truth
cases:
  nothing more: []
  d34 5 % off: [estimator.d34_scale=1.05]
  gradient: [estimator.kind=gradient]

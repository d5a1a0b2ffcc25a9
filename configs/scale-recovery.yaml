# yaml-language-server: $schema=schema.json
# Beyond the paper (2): a d34 prior 5 % off. Eq. (8) fixes D only up to scale, so the paper's
# law converges to 1.05·θ; the rotation block of D is orthonormal, which fixes the scale.
#   clhbvs run configs/scale-recovery.yaml
#   clhbvs run configs/scale-recovery.yaml --set estimator.scale_recovery=false  (the paper's)
extends: paper.yaml
name: scale-recovery

camera:
  model: rendered          # features detected in images (≈ 0.012 px corner noise)

estimator:
  d34: truth
  d34_scale: 1.05          # the prior is 5 % too large
  scale_recovery: true
  scale_delay_s: 2.0       # after the freeze at T_e

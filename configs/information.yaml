# yaml-language-server: $schema=schema.json
# The paper's experiment (Sec. IV) with CL-HBVS whose data term comes from the
# maximum-likelihood camera pose of all four tag corners (estimator.kind: ml), d34 estimated with
# it, on the paper's excitation, with the joints pulled towards mid-range in the null space of
# the task. Copy this config to learn the extrinsics at the information limit
# (configs/information-designed.yaml: the same on a designed excitation, README).
# What it gains: README, "Camera parameters at the information limit".
extends: paper.yaml
name: information

controller:
  # not in the paper: pull the joints towards mid-range in the null space of Ĵ_p; without it
  # the shoulder (joint 2) drifts into its limit after 50 s at 2 px (5 of 6 seeds)
  joint_centering_rad_s: 0.3

estimator:
  kind: ml                 # (34) with ξ = Ψ_e(θ̂ − θ_ml): the ML pose from every corner so far
  ml_points: tag           # the four corners' pixels (qe: Q_e's only, as (9))
  ml_d34: estimate         # the rigid model fixes the scale: d34 need not be known
  ml_every_ticks: 3        # a step on all data every 3 ticks (10 Hz; estimators/ml.py)
  d34: reference           # the prior, until the ML pose replaces it (at 0.5 s)

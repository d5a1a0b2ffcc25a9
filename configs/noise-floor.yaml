# yaml-language-server: $schema=schema.json
# configs/information.yaml at 1 px feature noise with the law fed filtered features: the learnt
# model's prediction from the joint reading plus the low-passed measured-minus-predicted
# residual (controller.feature_filter_s), from the first tick (kind ml's model is good within
# a second), and a reference image averaged over 10 s of the static tag.
# What it gains: README, "Tracking at the noise floor" (configs/sweeps/noise-floor.yaml).
extends: information.yaml
name: noise-floor

camera:
  pixel_noise_std_px: 1.0    # five times the lab's: where raw-pixel tracking is worst

controller:
  feature_filter_s: 60.0     # the residual's time constant: its noise √(g/(2−g)) ≈ 1.7 % of 1 px
  feature_filter_from: start

trajectory:
  reference_frames: 300      # 10 s of frames at 30 Hz: the reference image's noise 0.06 px

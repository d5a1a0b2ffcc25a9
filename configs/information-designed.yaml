# yaml-language-server: $schema=schema.json
# configs/information.yaml on a learning-window motion designed for kind ml's information in
# the window (`clhbvs design configs/information.yaml --data ml --span window`): a lower bound
# (0.108 → 0.057 % at 1 px), slightly lower errors up to 1 px, but a motion near the arm's
# reach, where 2 of 50 random θ̂(0) at 2 px take the elbow to full extension and lose the tag
# (README).
# What it gains: README, "Camera parameters at the information limit".
extends: information.yaml
name: information-designed

trajectory:
  # designed by `clhbvs design configs/information.yaml --data ml --span window --out …`
  # (seeded): kind ml's bound at 1 px (through D̂_r, [0, 25 s]) 0.108 % → 0.057 %. Within 30 px of the image border,
  # 0.25 m/s, 30 °/s, 0.3 rad inside the joint limits and the elbow 1.3 rad short of full
  # extension (IK every 0.1 s), half of libfranka's q̇/q̈ limits, and the closed loop at 0, 1 and
  # 2 px (seeds 0–2) without a joint limit or a lost tag (amplitudes × 0.85)
  excitation:
    until_s: 25.0
    position_amplitude_m: [0.2057, 0.1678, 0.0465]
    rotation_amplitude_deg: [11.46, 20.99, 0.03]
    frequency_hz: [0.098, 0.1139, 0.0715]

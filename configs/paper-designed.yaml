# yaml-language-server: $schema=schema.json
# Section IV of the CL-HBVS paper with a learning-window motion designed for information
# (`clhbvs design`): everything else as configs/paper.yaml.
extends: paper.yaml
name: paper-designed

trajectory:
  # designed by `clhbvs design configs/paper.yaml --out …` (seeded, --data paper): the bound of
  # the paper's own data at 1 px (through D̂_r, [0, 25 s]) 6.24 % → 0.96 %; kind ml's 0.108 % →
  # 0.095 %. Within 30 px of the image border, 0.25 m/s, 30 °/s, 0.3 rad inside the joint limits
  # (IK every 0.1 s), half of libfranka's q̇/q̈ limits, and the closed loop at 0 and 1 px (seeds
  # 0–2) without a joint limit or a lost tag. It predates the design's elbow margin and 2-px
  # check: at 2 px the servo's elbow reaches full extension on it (kind ml, seeds 0 and 3 of 6); no
  # design for the paper's law passes at 2 px without shrinking below the paper's bound
  # (README, "Excitation design")
  excitation:
    until_s: 25.0
    position_amplitude_m: [0.1185, 0.2421, 0.2456]
    rotation_amplitude_deg: [18.62, 3.99, 3.56]
    frequency_hz: [0.2774, 0.0935, 0.0748]

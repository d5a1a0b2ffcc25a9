# yaml-language-server: $schema=schema.json
# configs/lab.yaml with kind bundle on a learning-window motion designed for the Bayesian
# nuisance bound of the data kind bundle uses (the whole run) by `clhbvs design configs/lab.yaml
# --set estimator.kind=bundle --data bundle --bound nuisance --out …`, a seeded search whose
# bound leaves the joints and links out. With every nuisance in, measured over 20 labs
# (configs/sweeps/lab-designed.yaml), this motion's bound is θ 0.113 %, d34 1.53 mm (the
# paper's excitation: 0.136 %, 2.21 mm); the design command returns another motion, with more
# depth, whose d34 bound is higher (1.70 mm; θ 0.111 %; README): this one is kept. Within
# 30 px of the image border, 0.25 m/s, 30 °/s, 0.3 rad inside the joint limits and the elbow
# 1.3 rad short of full extension (IK every 0.1 s), half of libfranka's q̇/q̈ limits, and the
# closed loop at 0, 1 and 2 px (seeds 0–2) without a joint limit or a lost tag (amplitudes × 1).
# What it gains: README, "An excitation designed for the nuisance bound".
extends: lab.yaml
name: lab-designed

estimator:
  kind: bundle

trajectory:
  excitation:
    until_s: 25.0
    position_amplitude_m: [0.2424, 0.2396, 0.08]
    rotation_amplitude_deg: [7.17, 0.64, 27.06]
    frequency_hz: [0.1037, 0.0804, 0.1425]

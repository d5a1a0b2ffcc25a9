# yaml-language-server: $schema=schema.json
# Beyond the paper (3): the camera is knocked at 40 s (1.5°, 3 cm). The paper's frozen Ψ_e keeps
# pulling θ̂ to the old camera; estimator.change_detection watches the prediction error ε_p,
# restarts the learning window when it jumps, and θ̂ re-converges during the excitation at
# 42–67 s.
#   clhbvs run configs/camera-bump.yaml
#   clhbvs run configs/camera-bump.yaml --set estimator.change_detection=false \
#     --set estimator.scale_recovery=false                                    (the paper's law)
extends: paper.yaml
name: camera-bump

camera:
  bump: {t_s: 40.0, rotation_deg: [0.5, -0.8, 1.2], translation_m: [0.02, -0.02, 0.01]}

estimator:
  change_detection: true
  scale_recovery: true     # the bump also changes d34: recover the scale after each freeze
  scale_delay_s: 2.0

trajectory:
  excitation:              # 3-D motion in each learning window: 0–25 s and 42–67 s
    - {until_s: 25.0, position_amplitude_m: [0.12, 0.15, 0.12],
       rotation_amplitude_deg: [6.0, 6.0, 6.0], frequency_hz: [0.13, 0.21, 0.17]}
    - {from_s: 42.0, until_s: 67.0, position_amplitude_m: [0.12, 0.15, 0.12],
       rotation_amplitude_deg: [6.0, 6.0, 6.0], frequency_hz: [0.13, 0.21, 0.17]}

# yaml-language-server: $schema=schema.json
# Section IV of the CL-HBVS paper, reproduced in simulation.
# The paper's q(0) is in the real robot's joint convention and does not put the tag in view of
# this camera in pybullet's Panda: robot.q0 below was chosen (by IK) so that it does.
name: paper
seed: 0
duration_s: 100.0
physics_hz: 990.0          # ≈ 1 kHz, a whole multiple (33×) of the 30 Hz camera

camera:
  width_px: 640
  height_px: 480
  fps: 30.0
  K: [[608.0, 0.0, 327.0], [0.0, 608.0, 232.0], [0.0, 0.0, 1.0]]
  # true placement (simulator only): ≈ the paper's calibrated D̂_r, 1.8 m in front, 0.73 m high
  position_m: [1.808, 0.131, 0.726]
  look_at_m: [0.32, -0.05, 0.675]
  pixel_noise_std_px: 0.2

calibration:               # stands in for the paper's ViSP-calibrated D̂_r
  rotation_error_deg: 1.0
  translation_error_m: 0.02
  seed: 0

robot:
  q0: [-0.2048, -0.8899, -0.0216, -2.3135, 0.066, 1.5088, 0.3655]
  velocity_gain: 150.0
  tag:
    size_m: 0.2
    center_in_hand_m: [0.07, 0.0, 0.06]

controller:                # Sec. IV
  Kp: [4.0e-5, 4.0e-5, 0.2]
  Komega: [0.2, 0.2, 0.2]
  lambda_v: 2.0
  lambda_omega: 2.0

estimator:
  kind: composite
  gamma: 0.4
  kappa: 15.0
  rho: 3.0
  t_e_s: 25.0
  tau_d_s: 25.0
  theta0: [0.2263, 0.9567, 0.1830, 1.0000, -0.1830, 0.2263, -0.9567, 0.1000, -0.9567, 0.1830, 0.2263]
  d34: reference           # as the paper: d34 taken from the calibrated D̂_r
  regressor_filter_s: 0.3  # low-pass (Φ, y) before Ψ_e: cuts the noise bias (0 = raw law)

trajectory:
  # as the paper's lab: the designed base-frame trajectory becomes desired image features
  # through the calibrated D̂_r (`truth`: the idealised study, through the true camera)
  desired_through: reference
  # Q_e in the base frame; three sub-tasks between waypoints at 0 / 30 / 60 / 100 s
  waypoints:
    - {t_s: 0.0,   position_m: [0.35, -0.15, 0.50], rotation_deg: [0.0, 0.0, 0.0]}
    - {t_s: 30.0,  position_m: [0.30, -0.05, 0.56], rotation_deg: [0.0, 6.0, 8.0]}
    - {t_s: 60.0,  position_m: [0.40, -0.20, 0.44], rotation_deg: [5.0, -6.0, 0.0]}
    - {t_s: 100.0, position_m: [0.33, -0.10, 0.52], rotation_deg: [0.0, 0.0, -5.0]}
  excitation:              # genuinely 3-D motion inside the learning window (IE)
    until_s: 25.0
    position_amplitude_m: [0.12, 0.15, 0.12]
    rotation_amplitude_deg: [6.0, 6.0, 6.0]
    frequency_hz: [0.13, 0.21, 0.17]
  reference: {t_s: 0.0, position_m: [0.34, -0.12, 0.52], rotation_deg: [0.0, 0.0, 0.0]}

# yaml-language-server: $schema=schema.json
# Beyond the paper (1): the first 25 s are a straight line (no interval excitation); the
# 3-D excitation comes at 30–55 s. The paper's fixed window freezes Ψ_e at T_e = 25 s on
# poor data; estimator.window: excitation waits until λ_min(Ψ_e) ≥ σ.
#   clhbvs run configs/late-excitation.yaml            (excitation window)
#   clhbvs run configs/late-excitation.yaml --set estimator.window=at_t_e   (the paper's)
extends: paper.yaml
name: late-excitation

estimator:
  window: excitation
  sigma: 4.5
  window_timeout_s: 70.0   # fallback: freeze anyway after 70 s

trajectory:
  # Q_e in the base frame; three sub-tasks between waypoints at 0 / 25 / 60 / 100 s
  waypoints:
    - {t_s: 0.0,   position_m: [0.35, -0.15, 0.50], rotation_deg: [0.0, 0.0, 0.0]}
    - {t_s: 25.0,  position_m: [0.30, -0.05, 0.56], rotation_deg: [0.0, 6.0, 8.0]}
    - {t_s: 60.0,  position_m: [0.40, -0.20, 0.44], rotation_deg: [5.0, -6.0, 0.0]}
    - {t_s: 100.0, position_m: [0.33, -0.10, 0.52], rotation_deg: [0.0, 0.0, -5.0]}
  excitation:              # 3-D motion only at 30–55 s
    from_s: 30.0
    until_s: 55.0

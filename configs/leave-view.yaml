# yaml-language-server: $schema=schema.json
# The desired tag turns edge-on to the camera (100° about the vertical) and back: the tag is lost
# for a while. The robot holds, backs off in joint space to where it last saw the tag, and
# resumes visual tracking on re-detection. Rendered camera: the features come from images.
extends: paper.yaml
name: leave-view
duration_s: 30.0

camera:
  model: rendered
  pixel_noise_std_px: 0.0

target_lost:
  policy: backoff
  backoff_after_s: 0.5
  lookback_s: 1.0

trajectory:
  allow_leaving_view: true
  waypoints:
    - {t_s: 0.0,  position_m: [0.35, -0.15, 0.50]}
    - {t_s: 8.0,  position_m: [0.35, -0.15, 0.50], rotation_deg: [0.0, 0.0, 100.0]}
    - {t_s: 14.0, position_m: [0.35, -0.15, 0.50], rotation_deg: [0.0, 0.0, 100.0]}
    - {t_s: 22.0, position_m: [0.35, -0.15, 0.50]}
    - {t_s: 30.0, position_m: [0.33, -0.10, 0.52]}
  excitation: {position_amplitude_m: [0.0, 0.0, 0.0], rotation_amplitude_deg: [0.0, 0.0, 0.0]}

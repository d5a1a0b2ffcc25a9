# Beyond the paper, 1: the data-driven learning window against the paper's fixed T_e, 5 seeds.
#   clhbvs sweep configs/sweeps/beyond/late-excitation.yaml --workers 2
base: ../../late-excitation.yaml
name: beyond-late-excitation
# the reference image exact and the path facing the true camera, as the README's tables were
# measured (configs/sweeps/reference-knowledge.yaml measures what the lab's way costs)
set: [trajectory.reference_image=exact, trajectory.orientation_from=truth]
grid:
  estimator.window: [at_t_e, excitation]
  seed: [0, 1, 2, 3, 4]

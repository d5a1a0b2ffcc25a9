# Beyond the paper, 1: the data-driven learning window against the paper's fixed T_e, 5 seeds.
#   clhbvs sweep configs/sweeps/beyond/late-excitation.yaml --workers 2
base: ../../late-excitation.yaml
name: beyond-late-excitation
grid:
  estimator.window: [at_t_e, excitation]
  seed: [0, 1, 2, 3, 4]

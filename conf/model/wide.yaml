# The tiny model widened for the longer CPU experiment (experiment=cpu_full): same architecture and options,
# wider speech encoder and decoder (about 3x the tiny model's parameters).
defaults:
  - tiny
  - _self_
speech:
  hidden_dim: 64
  output_dim: 64
style:
  hidden_dim: 192
generator:
  hidden_dim: 320
  init_hidden_dim: 256

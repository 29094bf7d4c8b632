# @package _global_
# The longer CPU experiment of the synthetic corpus (issue 17): the full 135-minute corpus (synth=full: 19 styles
# x 3 takes of 135-149 s), a wider model (conf/model/wide.yaml), longer windows and style examples (longer than
# the slowest sway period, 2.6 s), more iterations. Sized for at most 90 minutes on a 2-core CPU, both variants
# side by side: about 1.9 s of CPU per iteration (measured 3.2 s at batch 32 x 120 on the loaded shared machine),
# 1500 iterations; the corpus and the evaluation of its longer held-out takes take the rest.
#   dvc exp run -S experiment=cpu_full
defaults:
  - override /synth: full
  - override /model: wide
  - _self_
train:
  iters: 1500
  batch_size: 24
  window: 96
  style_min: 256
  style_max: 384
  kl:
    center: 900
  # the schedule this experiment was sized and run with (train=ci decays every iteration from 2e-3 since)
  optimizer:
    lr: 1.0e-3
  lr_decay: 0.995
  lr_decay_every: 250

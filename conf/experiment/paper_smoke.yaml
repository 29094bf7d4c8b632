# @package _global_
# The paper experiment (conf/experiment/paper.yaml: data=zeggs, the paper's model, loss and generation) at
# CPU-test scale: the same code paths, a few iterations on small batches and windows. It runs on the replica
#   python -m pipeline.data.replica data/raw/zeggs && dvc exp run -S experiment=paper_smoke
# in a few minutes (tests/stages/test_realdata_e2e.py).
defaults:
  - paper
  - _self_
train:
  iters: 4
  batch_size: 2
  window: 32
  style_min: 64
  style_max: 96
  log_every: 1
  checkpoint_every: 2
  # One thread per variant, both at once: on a shared 2-core CPU two threads per process contend (an
  # iteration took 23 s wall for 8 s of CPU against 6 s on one thread, load average 13).
  threads: 1
  jobs: 2
  kl:
    center: 2
  eval:
    batches: 1
    batch_size: 2
# The replica's takes are 4-5 s long: windows that fit them.
generate:
  label_window: 128
  # The paper decoder's per-frame loop at batch 2 reads its ~50 MB of recurrent weights every frame: int8
  # weights (a tested path, benchmarks/generate.py) cut the generate stages' CPU time 3.6x on a 2-core CPU.
  precision: int8
evaluate:
  figures:
    pca_window_s: 2.0
  previews:                      # rendering is the default pipeline's, on the same 75-joint skeleton (its
    heldout: 0                   # end-to-end test renders them); here it cost a tenth of the smoke's time
    unseen: 0
  real_speech:                   # the 12 LJ Speech clips with one example style (not three), one seed
    styles: [Neutral]
    seeds: 1

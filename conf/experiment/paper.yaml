# @package _global_
# The paper's full setting: the real ZEGGS data, the 25.5M-parameter model, 120k iterations (a GPU job).
#   dvc exp run -S experiment=paper       (or: python -m pipeline.train variant=all after composing it)
defaults:
  - override /data: zeggs
  - override /model: zeggs
  - override /train: paper
features:
  audio_std: pooled              # the authors' normalisation (compatible with their speech encoder)

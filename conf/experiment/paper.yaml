# @package _global_
# The paper's full setting: the real ZEGGS data, the 25.5M-parameter model, 120k iterations (a GPU job),
# and the authors' generation and evaluation (docs/departures.md lists what differs by default and why).
#   dvc exp run -S experiment=paper       (or: python -m pipeline.stages.train variant=all experiment=paper)
defaults:
  - override /data: zeggs
  - override /model: zeggs
  - override /train: paper
  - override /generate: paper    # the authors' generation options
features:
  audio_std: pooled              # the authors' normalisation (compatible with their speech encoder)
evaluate:
  require_mean_first_pose: false # the clips above start from the example, not the mean pose

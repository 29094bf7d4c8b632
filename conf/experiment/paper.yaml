# @package _global_
# The paper's full setting: the real ZEGGS data, the 25.5M-parameter model, 120k iterations (a GPU job),
# and the authors' generation and evaluation (docs/departures.md lists what differs by default and why).
#   dvc exp run -S experiment=paper       (or: python -m pipeline.train variant=all after composing it)
defaults:
  - override /data: zeggs
  - override /model: zeggs
  - override /train: paper
features:
  audio_std: pooled              # the authors' normalisation (compatible with their speech encoder)
generate:
  first_pose: example            # the style example's first frame (the authors' default first pose)
  blend_in_seconds: 0.0          # no fade from the first pose: the network's own first frames
  foot_lock:
    enabled: false               # the network's own feet (foot locking is not in the paper)
  gaze_target: first_pose        # the median look-at point of the first-pose clip (the authors' generate.py)
  blend_seconds: 0.0             # transitions switch style at once, piecewise over time (docs/authors.md, "Generation")
  stage:
    first_pose: example          # evaluation clips start from their style example's first frame, as the authors'
evaluate:
  require_mean_first_pose: false # the clips above start from the example, not the mean pose

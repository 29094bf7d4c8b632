# The authors' generation (their generate.py): `generate=paper` for the command, `experiment=paper` for the
# pipeline (conf/experiment/paper.yaml selects it).
defaults:
  - default
  - _self_
first_pose: example            # the style example's first frame (the authors' default first pose)
blend_in_seconds: 0.0          # no fade from the first pose: the network's own first frames
foot_lock:
  enabled: false               # the network's own feet (foot locking is not in the paper)
gaze_target: first_pose        # the median look-at point of the first-pose clip (the authors' generate.py)
blend_seconds: 0.0             # transitions switch style at once, piecewise over time (docs/authors.md, "Generation")
stage:
  first_pose: example          # evaluation clips start from their style example's first frame, as the authors'

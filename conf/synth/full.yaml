# The benchmark-sized synthetic corpus: the CI settings with 19 styles x 3 takes of 135-149 s
# (about 135 minutes, the size of the real dataset). Select with `synth=full`.
defaults:
  - ci
  - _self_

take_seconds: [135.0, 149.0]

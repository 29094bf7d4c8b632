# Root Hydra config. DVC's Hydra integration composes this into params.yaml
# (`dvc exp run -S data=zeggs`); `dvc repro` reads the committed params.yaml.
defaults:
  - data: synthetic
  - synth: ci
  - audio: zeggs
  - features: default
  - model: tiny
  - train: ci
  - generate: default
  - evaluate: default
  - stats: paper
  - _self_
  - experiment: null

seed: 1234
paths:
  processed: data/processed
  models: models
  outputs: outputs
  reports: reports

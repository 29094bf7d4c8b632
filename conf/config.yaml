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
  - limits: default
  - _self_
  - experiment: null

seed: 1234
paths:
  raw: data/raw                  # the user's data: read-only to every stage (pipeline/io.py refuses writes)
  synthetic: data/synthetic      # the synthetic corpus, written by the `synthesize` stage only
  processed: data/processed
  models: models
  outputs: outputs
  reports: reports
  ratings: data/ratings          # the simulated study's ratings (`simulate_ratings`)
  # Short-lived files of a stage (the features workers' rows on their way into the output): a memory-backed
  # folder spares the disk their writes (4.4 GB on the full corpus). Used while it has scratch_min_free_mb
  # free, else (and with null) the output's own temporary folder. No stage's output depends on it.
  scratch: /dev/shm
  scratch_min_free_mb: 2048

# Generated from conf/ by `python -m pipeline.config`; do not edit by hand.
data:
  source: synthetic
  raw_dir: data/raw/synthetic
  info_csv: data/raw/synthetic/info.csv
  zip: null
  fps: 60
  unseen_style: Speech
  styles:
  - Agreement
  - Angry
  - Disagreement
  - Distracted
  - Flirty
  - Happy
  - Laughing
  - Neutral
  - Old
  - Pensive
  - Relaxed
  - Sad
  - Sarcastic
  - Scared
  - Sneaky
  - Speech
  - Still
  - Threatening
  - Tired
synth: {}
audio:
  sample_rate: 16000
  loudness_lufs: -20.0
  n_fft: 800
  hop_length: 200
  n_mels: 80
  fmin: 20.0
  fmax: 7600.0
  min_amplitude: 1.25e-08
  db_range: 158.06
features:
  mirror: true
  speed_ratios: []
  stats_trim: 2
  spine_joint: Spine2
  head_joint: Head
  gaze_distance: 100.0
  workers: 2
model:
  n_joints: 75
  audio_dim: 81
  speech:
    hidden_dim: 32
    output_dim: 32
    kernel_size: 31
    dropout: 0.1
  style:
    hidden_dim: 128
    embedding_dim: 32
    heads: 2
    conv_dropout: 0.1
    attn_dropout: 0.1
    kernel_size: 3
  generator:
    hidden_dim: 192
    layers: 1
    init_hidden_dim: 192
train: {}
generate: {}
evaluate: {}
stats: {}
seed: 1234
paths:
  processed: data/processed
  models: models
  outputs: outputs
  reports: reports

# The ZeroEGGS pipeline. `dvc repro` runs it on the synthetic corpus (the default in params.yaml);
# `dvc exp run -S data=zeggs` composes conf/ with Hydra for the real dataset.
stages:
  synthesize:
    cmd: python -m pipeline.data.synthetic
    deps:
      - pipeline/data/synthetic.py
      - pipeline/data/speech_synth.py
      - pipeline/data/zeggs_skeleton.py
      - pipeline/motion/bvh.py
    params:
      - seed
      - synth
      - data.raw_dir
      - data.styles
    outs:
      - data/raw/synthetic

  ingest:
    cmd: python -m pipeline.data.ingest
    deps:
      - pipeline/data/ingest.py
      - pipeline/motion/bvh.py
      - pipeline/audio.py
      - ${data.raw_dir}
    params:
      - data
      - paths.processed
    outs:
      - data/processed/manifest.csv

  features:
    cmd: python -m pipeline.data.featurize
    deps:
      - pipeline/data/featurize.py
      - pipeline/motion
      - pipeline/audio.py
      - data/processed/manifest.csv
    params:
      - audio
      - features
      - data.fps
    outs:
      - data/processed/features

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

  simulate_ratings:
    cmd: python -m analysis.simulate --params params.yaml --out data/ratings/simulated.csv
    deps:
      - analysis/simulate.py
      - analysis/options.py
      - analysis/errors.py
    params:
      - stats.simulate
    outs:
      - data/ratings/simulated.csv

  stats:
    cmd: python -m analysis data/ratings/simulated.csv --out reports/stats --params params.yaml
    deps:
      - data/ratings/simulated.csv
      - analysis/__main__.py
      - analysis/ratings.py
      - analysis/anova.py
      - analysis/art.py
      - analysis/posthoc.py
      - analysis/tukey.py
      - analysis/normality.py
      - analysis/report.py
      - analysis/plots.py
      - analysis/options.py
      - analysis/errors.py
    params:
      - stats.analysis
    outs:
      - reports/stats/descriptives.csv
      - reports/stats/normality.csv
      - reports/stats/anova.csv
      - reports/stats/posthoc.csv
      - reports/stats/selection.csv
      - reports/stats/excluded.csv
      - reports/stats/table.csv
      - reports/stats/table.md
    plots:
      - reports/stats/boxplot.png
      - reports/stats/interaction.png

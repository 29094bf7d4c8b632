# The ZeroEGGS pipeline. `dvc repro` runs it on the synthetic corpus (the default in params.yaml);
# `dvc exp run -S data=zeggs` composes conf/ with Hydra for the real dataset.
stages:
  # `data.synthesize` and `data.extract` are lists: one stage per entry, none where the list is empty.
  # The synthetic corpus (data=synthetic) writes only paths.synthetic; data=zeggs synthesises nothing and
  # extracts the release's split zip into data.extract_dir. Nothing writes inside the user's data/raw/.
  synthesize:
    foreach: ${data.synthesize}
    do:
      cmd: python -m pipeline.data.synthetic
      deps:
        - pipeline/data/synthetic.py
        - pipeline/data/speech_synth.py
        - pipeline/data/espeak.py
        - pipeline/data/espeak_engine.py
        - pipeline/data/room.py
        - pipeline/assets/words
        - pipeline/data/zeggs_skeleton.py
        - pipeline/motion/bvh.py
      params:
        - seed
        - synth
        - paths.synthetic
        - data.styles
      outs:
        - ${paths.synthetic}

  extract:
    foreach: ${data.extract}
    do:
      cmd: python -m pipeline.data.split_zip
      deps:
        - pipeline/data/split_zip.py
        - ${data.archive_dir}
      params:
        - data.archive
        - data.extract_dir
      outs:
        - ${data.extract_dir}

  ingest:
    cmd: python -m pipeline.data.ingest
    deps:
      - pipeline/data/ingest.py
      - pipeline/motion/bvh.py
      - pipeline/audio.py
      - ${data.raw_dir}
      - ${data.info_csv}
    params:
      - data
      - paths.processed
    outs:
      - data/processed/manifest.csv
      - data/processed/offset_spread.csv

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

  train:
    # Both variants in one stage, trained side by side (train.jobs processes at once; DVC runs stages one
    # at a time). Each variant's outputs are the same as `python -m pipeline.train variant=<name>` alone.
    cmd: python -m pipeline.train variant=all,no_oration
    deps:
      - pipeline/train.py
      - pipeline/model
      - pipeline/data/windows.py
      - pipeline/data/splits.py
      - pipeline/motion
      - data/processed/features
    params:
      - seed
      - model
      - train
      - data.unseen_style
    outs:
      - models/all/checkpoint.pt:
          persist: true     # so that `train.resume=true` can continue an interrupted run
      - models/all/stats.npz
      - models/all/takes.csv
      - models/no_oration/checkpoint.pt:
          persist: true
      - models/no_oration/stats.npz
      - models/no_oration/takes.csv
    metrics:
      - models/all/metrics.json:
          cache: false
      - models/no_oration/metrics.json:
          cache: false
    plots:
      - models/all/plots/loss.csv:
          cache: false
          x: iter
          y: loss
      - models/no_oration/plots/loss.csv:
          cache: false
          x: iter
          y: loss

  labels:
    foreach: [all, no_oration]
    do:
      cmd: python -m pipeline.generation.labels model=${item}
      deps:
        - pipeline/generation/labels.py
        - pipeline/generation/style.py
        - models/${item}/checkpoint.pt
        - data/processed/features
      params:
        - generate.label_window
      outs:
        - models/${item}/style_labels.npz

  generate:
    foreach:
      heldout: {model: all}
      unseen: {model: no_oration}
    do:
      cmd: python -m pipeline.generation.stage set=${key}
      deps:
        - pipeline/generate.py
        - pipeline/generation
        - pipeline/model
        - pipeline/motion
        - pipeline/audio.py
        - data/processed/manifest.csv
        - ${data.raw_dir}
        - models/${item.model}/checkpoint.pt
      params:
        - seed
        - audio
        - features
        - generate
        - data.unseen_style
        - paths
      outs:
        - outputs/${key}

  evaluate:
    cmd: python -m pipeline.evaluate
    deps:
      - pipeline/evaluate.py
      - pipeline/evaluation
      - pipeline/metrics.py
      - pipeline/render.py
      - pipeline/generate.py
      - pipeline/generation
      - pipeline/model
      - pipeline/motion
      - pipeline/audio.py
      - data/processed/manifest.csv
      - data/processed/features
      - ${data.raw_dir}
      - models/all/checkpoint.pt
      - models/all/plots/loss.csv
      - models/no_oration/checkpoint.pt
      - models/no_oration/plots/loss.csv
      - outputs/heldout
      - outputs/unseen
      - pipeline/assets/ljspeech
    params: [evaluate, generate, features, audio, data.fps, data.unseen_style, data.raw_dir, paths]
    metrics:
      - reports/metrics.json:
          cache: false
    plots:
      - reports/figures:
          cache: false
    outs:
      - reports/plots:
          cache: false
      - reports/previews

  simulate_ratings:
    cmd: python -m analysis.simulate --params params.yaml --out data/ratings/simulated.csv
    deps:
      - analysis/simulate.py
      - analysis/options.py
      - analysis/errors.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/cli.py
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
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/cli.py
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

plots:
  - reports/plots/heldout_style_following_hand_height.csv: {template: scatter, x: example, y: generated}
  - reports/plots/heldout_style_following_sway.csv: {template: scatter, x: example, y: generated}
  - reports/plots/style_pca.csv: {template: scatter, x: pc1, y: pc2}
  - reports/plots/unseen_hand_height_by_style.csv: {template: bar_horizontal, x: hand_height, y: style}

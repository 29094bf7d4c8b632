# The ZeroEGGS pipeline. `dvc repro` runs it on the synthetic corpus (the default in params.yaml);
# `dvc exp run -S data=zeggs` composes conf/ with Hydra for the real dataset.
#
# Each stage runs `python -m pipeline.stages.<stage>` (pipeline/stages/<stage>.py). Its `deps` list every file
# of the repository that the module can import (tests/stages/test_stage_deps.py builds the import closure and
# fails when one is missing) and the data it reads; its `params` are exactly the keys the module reads: it
# gets params.yaml cut down to them (pipeline.config.stage_config), so reading another one fails.
stages:
  # `data.synthesize` and `data.extract` are lists: one stage per entry, none where the list is empty.
  # The synthetic corpus (data=synthetic) writes only paths.synthetic; data=zeggs synthesises nothing and
  # extracts the release's split zip into data.extract_dir. Nothing writes inside the user's data/raw/.
  synthesize:
    foreach: ${data.synthesize}
    do:
      cmd: python -m pipeline.stages.synthesize
      deps:
        - pipeline/limits.py
        - pipeline/locations.py
        - pipeline/motion/decimal_text.py
        - pipeline/__init__.py
        - pipeline/cli.py
        - pipeline/config.py
        - pipeline/config_numbers.py
        - pipeline/data/options.py
        - pipeline/data/__init__.py
        - pipeline/data/espeak.py
        - pipeline/data/espeak_engine.py
        - pipeline/data/room.py
        - pipeline/data/speech_synth.py
        - pipeline/data/synthetic.py
        - pipeline/data/zeggs_skeleton.py
        - pipeline/errors.py
        - pipeline/io.py
        - pipeline/motion/__init__.py
        - pipeline/motion/bvh.py
        - pipeline/motion/rotations.py
        - pipeline/motion/quat_parts.py
        - pipeline/motion/skeleton.py
        - pipeline/stages/__init__.py
        - pipeline/stages/synthesize.py
        - pipeline/assets/words
        - pipeline/workers.py
      params:
        - seed
        - synth
        - paths.synthetic
        - data.styles
        - data.fps
      outs:
        - ${paths.synthetic}

  extract:
    foreach: ${data.extract}
    do:
      cmd: python -m pipeline.stages.extract
      deps:
        - pipeline/limits.py
        - pipeline/locations.py
        - pipeline/__init__.py
        - pipeline/cli.py
        - pipeline/config.py
        - pipeline/config_numbers.py
        - pipeline/data/options.py
        - pipeline/data/__init__.py
        - pipeline/data/split_zip.py
        - pipeline/errors.py
        - pipeline/io.py
        - pipeline/stages/__init__.py
        - pipeline/stages/extract.py
        - ${data.archive_dir}
      params:
        - data.archive
        - data.extract_dir
      outs:
        - ${data.extract_dir}

  ingest:
    cmd: python -m pipeline.stages.ingest
    deps:
      - pipeline/limits.py
      - pipeline/locations.py
      - pipeline/motion/decimal_text.py
      - pipeline/__init__.py
      - pipeline/audio.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/config_numbers.py
      - pipeline/data/options.py
      - pipeline/data/__init__.py
      - pipeline/data/ingest.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/motion/__init__.py
      - pipeline/motion/bvh.py
      - pipeline/motion/mirror.py
      - pipeline/motion/rotations.py
      - pipeline/motion/quat_parts.py
      - pipeline/motion/skeleton.py
      - pipeline/stages/__init__.py
      - pipeline/stages/ingest.py
      - ${data.raw_dir}
      - ${data.info_csv}
    params:
      - data
      - paths.processed
    outs:
      - ${paths.processed}/manifest.csv
      - ${paths.processed}/offset_spread.csv

  features:
    cmd: python -m pipeline.stages.features
    deps:
      - pipeline/limits.py
      - pipeline/locations.py
      - pipeline/motion/decimal_text.py
      - pipeline/motion/resample.py
      - pipeline/__init__.py
      - pipeline/audio.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/config_numbers.py
      - pipeline/data/options.py
      - pipeline/data/__init__.py
      - pipeline/data/featurize.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/motion/__init__.py
      - pipeline/motion/bvh.py
      - pipeline/motion/features.py
      - pipeline/motion/kinematics.py
      - pipeline/motion/mirror.py
      - pipeline/motion/rotations.py
      - pipeline/motion/quat_parts.py
      - pipeline/motion/skeleton.py
      - pipeline/motion/torch_rotations.py
      - pipeline/scratch.py
      - pipeline/stages/__init__.py
      - pipeline/stages/features.py
      - ${paths.processed}/manifest.csv
      - pipeline/workers.py
    params:
      - audio
      - features
      - data.fps
      - paths.processed
      - paths.scratch
      - paths.scratch_min_free_mb
    outs:
      - ${paths.processed}/features

  train:
    # Both variants in one stage, trained side by side (train.jobs processes at once; DVC runs stages one
    # at a time). Each variant's outputs are the same as `python -m pipeline.stages.train variant=<name>` alone.
    # The loss table and metrics.json are rewritten at every logged row, so `dvc plots show` follows a run.
    cmd: python -m pipeline.stages.train variant=all,no_oration
    deps:
      - pipeline/generation/__init__.py
      - pipeline/generation/checkpoint.py
      - pipeline/limits.py
      - pipeline/locations.py
      - pipeline/motion/skeleton.py
      - pipeline/__init__.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/data/options.py
      - pipeline/config_numbers.py
      - pipeline/data/__init__.py
      - pipeline/data/speech_aug.py
      - pipeline/data/splits.py
      - pipeline/data/windows.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/model/__init__.py
      - pipeline/model/character.py
      - pipeline/model/folded.py
      - pipeline/model/generator.py
      - pipeline/model/onednn.py
      - pipeline/model/gesture_latent.py
      - pipeline/model/losses.py
      - pipeline/model/speech_encoder.py
      - pipeline/model/style_encoder.py
      - pipeline/model/training.py
      - pipeline/model/zeggs.py
      - pipeline/motion/__init__.py
      - pipeline/motion/features.py
      - pipeline/motion/kinematics.py
      - pipeline/motion/rotations.py
      - pipeline/motion/quat_parts.py
      - pipeline/motion/torch_rotations.py
      - pipeline/stages/__init__.py
      - pipeline/stages/train.py
      - ${paths.processed}/features
    params:
      - seed
      - model
      - train
      - audio
      - features
    outs:
      - ${paths.models}/all/checkpoint.pt:
          persist: true     # so that `train.resume=true` can continue an interrupted run
      - ${paths.models}/all/stats.npz
      - ${paths.models}/all/takes.csv
      - ${paths.models}/no_oration/checkpoint.pt:
          persist: true
      - ${paths.models}/no_oration/stats.npz
      - ${paths.models}/no_oration/takes.csv
    metrics:
      - ${paths.models}/all/metrics.json:
          cache: false
      - ${paths.models}/no_oration/metrics.json:
          cache: false
    plots:
      - ${paths.models}/all/plots/loss.csv:
          cache: false
          x: iter
          y: loss
      - ${paths.models}/no_oration/plots/loss.csv:
          cache: false
          x: iter
          y: loss

  labels:
    foreach: [all, no_oration]
    do:
      cmd: python -m pipeline.stages.labels variant=${item}
      deps:
        - pipeline/limits.py
        - pipeline/locations.py
        - pipeline/motion/decimal_text.py
        - pipeline/motion/resample.py
        - pipeline/numerics.py
        - pipeline/__init__.py
        - pipeline/cli.py
        - pipeline/config.py
        - pipeline/data/__init__.py
        - pipeline/config_numbers.py
        - pipeline/data/options.py
        - pipeline/errors.py
        - pipeline/generation/__init__.py
        - pipeline/generation/checkpoint.py
        - pipeline/generation/labels.py
        - pipeline/generation/style.py
        - pipeline/io.py
        - pipeline/model/__init__.py
        - pipeline/model/character.py
        - pipeline/model/folded.py
        - pipeline/model/generator.py
        - pipeline/model/onednn.py
        - pipeline/model/gesture_latent.py
        - pipeline/model/speech_encoder.py
        - pipeline/model/style_encoder.py
        - pipeline/model/zeggs.py
        - pipeline/motion/__init__.py
        - pipeline/motion/bvh.py
        - pipeline/motion/features.py
        - pipeline/motion/kinematics.py
        - pipeline/motion/rotations.py
        - pipeline/motion/quat_parts.py
        - pipeline/motion/skeleton.py
        - pipeline/motion/torch_rotations.py
        - pipeline/stages/__init__.py
        - pipeline/stages/labels.py
        - ${paths.models}/${item}/checkpoint.pt
        - ${paths.processed}/features
      params:
        - generate.label_window
        - paths.models
        - paths.processed
      outs:
        - ${paths.models}/${item}/style_labels.npz

  generate:
    foreach:
      heldout: {model: all}
      unseen: {model: no_oration}
    do:
      cmd: python -m pipeline.stages.generate set=${key}
      deps:
        - pipeline/generation/foot_lock.py
        - pipeline/limits.py
        - pipeline/locations.py
        - pipeline/motion/decimal_text.py
        - pipeline/motion/resample.py
        - pipeline/numerics.py
        - pipeline/__init__.py
        - pipeline/audio.py
        - pipeline/cli.py
        - pipeline/config.py
        - pipeline/data/__init__.py
        - pipeline/data/options.py
        - pipeline/config_numbers.py
        - pipeline/errors.py
        - pipeline/generation/__init__.py
        - pipeline/generation/blend_in.py
        - pipeline/generation/checkpoint.py
        - pipeline/generation/decoder.py
        - pipeline/generation/generator.py
        - pipeline/generation/options.py
        - pipeline/generation/sets.py
        - pipeline/generation/style.py
        - pipeline/io.py
        - pipeline/model/__init__.py
        - pipeline/model/character.py
        - pipeline/model/folded.py
        - pipeline/model/generator.py
        - pipeline/model/onednn.py
        - pipeline/model/gesture_latent.py
        - pipeline/model/speech_encoder.py
        - pipeline/model/style_encoder.py
        - pipeline/model/zeggs.py
        - pipeline/motion/__init__.py
        - pipeline/motion/bvh.py
        - pipeline/motion/features.py
        - pipeline/motion/kinematics.py
        - pipeline/motion/rotations.py
        - pipeline/motion/quat_parts.py
        - pipeline/motion/skeleton.py
        - pipeline/motion/torch_rotations.py
        - pipeline/stages/__init__.py
        - pipeline/stages/generate.py
        - ${paths.processed}/manifest.csv
        - ${data.raw_dir}
        - ${paths.models}/${item.model}/checkpoint.pt
        - pipeline/workers.py
      params:
        - seed
        - generate
        - paths.processed
        - paths.models
        - paths.outputs
      outs:
        - ${paths.outputs}/${key}

  evaluate:
    cmd: python -m pipeline.stages.evaluate
    deps:
      - pipeline/evaluation/metrics.py
      - pipeline/generation/foot_lock.py
      - pipeline/limits.py
      - pipeline/locations.py
      - pipeline/motion/decimal_text.py
      - pipeline/motion/resample.py
      - pipeline/numerics.py
      - pipeline/__init__.py
      - pipeline/audio.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/data/__init__.py
      - pipeline/data/options.py
      - pipeline/config_numbers.py
      - pipeline/errors.py
      - pipeline/evaluation/__init__.py
      - pipeline/evaluation/context.py
      - pipeline/evaluation/data.py
      - pipeline/evaluation/figures.py
      - pipeline/evaluation/model_figures.py
      - pipeline/evaluation/options.py
      - pipeline/evaluation/real_speech.py
      - pipeline/evaluation/scores.py
      - pipeline/evaluation/style_following.py
      - pipeline/evaluation/suite.py
      - pipeline/generation/__init__.py
      - pipeline/generation/blend_in.py
      - pipeline/generation/checkpoint.py
      - pipeline/generation/decoder.py
      - pipeline/generation/generator.py
      - pipeline/generation/options.py
      - pipeline/generation/sets.py
      - pipeline/generation/style.py
      - pipeline/io.py
      - pipeline/model/__init__.py
      - pipeline/model/character.py
      - pipeline/model/folded.py
      - pipeline/model/generator.py
      - pipeline/model/onednn.py
      - pipeline/model/gesture_latent.py
      - pipeline/model/speech_encoder.py
      - pipeline/model/style_encoder.py
      - pipeline/model/zeggs.py
      - pipeline/motion/__init__.py
      - pipeline/motion/bvh.py
      - pipeline/motion/features.py
      - pipeline/motion/kinematics.py
      - pipeline/motion/rotations.py
      - pipeline/motion/quat_parts.py
      - pipeline/motion/skeleton.py
      - pipeline/motion/torch_rotations.py
      - pipeline/render.py
      - pipeline/stages/__init__.py
      - pipeline/stages/evaluate.py
      - ${paths.processed}/manifest.csv
      - ${paths.processed}/features
      - ${data.raw_dir}
      - ${paths.models}/all/checkpoint.pt
      - ${paths.models}/all/plots/loss.csv
      - ${paths.models}/no_oration/checkpoint.pt
      - ${paths.models}/no_oration/plots/loss.csv
      - ${paths.outputs}/heldout
      - ${paths.outputs}/unseen
      - pipeline/assets/ljspeech
      - pipeline/workers.py
    params:
      - evaluate
      - generate
      - features
      - audio
      - data.fps
      - data.unseen_style
      - data.raw_dir
      - paths
    metrics:
      - ${paths.reports}/metrics.json:
          cache: false
    plots:
      - ${paths.reports}/figures   # cached: the PNGs travel through the DVC remote, not git
    outs:
      - ${paths.reports}/plots:
          cache: false
      - ${paths.reports}/previews

  simulate_ratings:
    cmd: python -m pipeline.stages.simulate_ratings
    deps:
      - pipeline/limits.py
      - pipeline/locations.py
      - analysis/__init__.py
      - analysis/errors.py
      - analysis/simulate.py
      - pipeline/__init__.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/data/__init__.py
      - pipeline/config_numbers.py
      - pipeline/data/options.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/stages/__init__.py
      - pipeline/stages/simulate_ratings.py
    params:
      - stats.simulate
      - paths.ratings
    outs:
      - ${paths.ratings}/simulated.csv

  stats:
    cmd: python -m pipeline.stages.stats
    deps:
      - pipeline/limits.py
      - pipeline/locations.py
      - analysis/__init__.py
      - analysis/anova.py
      - analysis/art.py
      - analysis/errors.py
      - analysis/normality.py
      - analysis/options.py
      - analysis/plots.py
      - analysis/posthoc.py
      - analysis/ratings.py
      - analysis/report.py
      - analysis/tukey.py
      - analysis/write.py
      - pipeline/__init__.py
      - pipeline/cli.py
      - pipeline/config.py
      - pipeline/data/__init__.py
      - pipeline/config_numbers.py
      - pipeline/data/options.py
      - pipeline/errors.py
      - pipeline/io.py
      - pipeline/stages/__init__.py
      - pipeline/stages/stats.py
      - ${paths.ratings}/simulated.csv
    params:
      - stats.analysis
      - paths.ratings
      - paths.reports
    outs:
      - ${paths.reports}/stats/descriptives.csv
      - ${paths.reports}/stats/normality.csv
      - ${paths.reports}/stats/anova.csv
      - ${paths.reports}/stats/posthoc.csv
      - ${paths.reports}/stats/selection.csv
      - ${paths.reports}/stats/excluded.csv
      - ${paths.reports}/stats/table.csv
      - ${paths.reports}/stats/table.md
    plots:
      - ${paths.reports}/stats/boxplot.png
      - ${paths.reports}/stats/interaction.png

plots:
  - reports/plots/heldout_style_following_hand_height.csv: {template: scatter, x: example, y: generated}
  - reports/plots/heldout_style_following_sway.csv: {template: scatter, x: example, y: generated}
  - reports/plots/style_pca.csv: {template: scatter, x: pc1, y: pc2}
  - reports/plots/unseen_hand_height_by_style.csv: {template: bar_horizontal, x: hand_height, y: style}

"""The DVC stages, one module per stage of dvc.yaml and named as it: `python -m pipeline.stages.<stage>`.

Each reads its parameters once (`pipeline.config.stage_config`: params.yaml cut down to the keys the stage
declares, the same list as its dvc.yaml `params`), calls library code and writes its outputs. Nothing in the
library imports a stage.
"""

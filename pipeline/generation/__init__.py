"""Generation: checkpoints, the fast recurrent loop, style control, the `Generator` API (`generator.py`),
CSV batch mode and the evaluation's output sets. The commands are in `pipeline.commands`, the DVC stages in
`pipeline.stages`."""

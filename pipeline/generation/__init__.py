"""Generation: checkpoints, the fast recurrent loop, style control, CSV batch mode and the DVC stages.

The user-facing API and CLI are in `pipeline.generate`; these modules hold its parts.
"""

"""User-study statistics of ZeroEGGS (MUSHRA ratings): rm-ANOVA, ART, post-hoc contrasts, Table 2.

Imports no torch and none of the motion or model code, so analysts can run it on their own ratings
(`python -m pipeline.commands.analysis ratings=ratings.csv out=DIR`).
"""
from analysis.errors import UserError

__all__ = ["UserError"]

"""User-study statistics of ZeroEGGS (MUSHRA ratings): rm-ANOVA, ART, post-hoc contrasts, Table 2.

Stand-alone: imports neither torch nor `pipeline`, so analysts can install and run it on their own ratings
(`python -m analysis ratings.csv --out DIR`).
"""
from analysis.errors import UserError

__all__ = ["UserError"]

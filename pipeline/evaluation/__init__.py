"""Building blocks of the `evaluate` stage: loading clips, scoring sets, style following, figures, previews."""

mirror: true
# Extra copies resampled to these length ratios (the authors add 0.9); [] for none.
speed_ratios: []
# Frames skipped at each end of every take when computing normalisation statistics.
stats_trim: 2

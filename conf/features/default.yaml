mirror: true
# Extra copies resampled to these length ratios (the authors add 0.9); [] for none.
speed_ratios: []
# Frames skipped at each end of every take when computing normalisation statistics.
stats_trim: 2
# Joints that define the character root (position) and the target facing direction.
spine_joint: Spine2
head_joint: Head
# How far ahead of the root the target facing point lies, in cm.
gaze_distance: 100.0
# Worker processes (takes are processed in parallel).
workers: 2

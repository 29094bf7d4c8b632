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
# Audio normalisation: per_dim (each of the 81 bins by its own std) or pooled (one std over all bins, as
# in the authors' statistics; their speech encoder expects it). Pooled, the mel bins vary by about 0.05
# after normalisation (the energy bin dominates the pooled std): the speech input is then nearly
# constant, and the small CPU model never learns to use it in its few hundred iterations.
audio_std: per_dim

# The `evaluate` stage (pipeline/evaluation/suite.py): objective metrics, style following, figures, previews.
# Metric thresholds mirror the defaults of pipeline/evaluation/metrics.py; change them here, never in code.
sets: [heldout, unseen]          # output sets under paths.outputs, each with a manifest.csv
heldout_set: heldout             # the set whose style following is scored (style_corr_*)
unseen_set: unseen               # the set scored for the unseen style (oration_*)
# Refuse to score a clip generated from the example's own first frame (docs/findings.md): the manifest's
# first_pose column must read `mean` when present; without the column a warning is logged.
require_mean_first_pose: true
fd:
  window: 30                     # frames per window of the raw-feature FD
  stride: 10
  frame_components: 16           # per-frame PCA components of the reference (plus the residual norm)
kinetic_segment_s: 2.0           # FID_k descriptors per segment of this length (more samples than per clip)
hist_bins: 50                    # Hellinger histograms
hist_upper_percentile: 99.5      # histogram bins end here (larger values count in the last bin): robust to a pop
beat:
  sigma: 3.0                     # frames (Li et al. 2021)
  smooth: 5.0                    # Gaussian smoothing of upper-body speed before finding minima, frames
  onset_hop_s: 0.01
foot:
  contact_height: 5.0            # cm above the foot's lowest point
  contact_vspeed: 15.0           # cm/s
style_probe:
  # A generator parameter of the synthetic corpus is "measured" by a ridge regression from motion
  # descriptors, fitted on the training takes' ground truth only; a parameter counts as measurable when
  # the probe's correlation with the true value on the held-out ground truth reaches min_gt_corr.
  ridge_alpha: 1.0
  min_gt_corr: 0.7
figures:
  dpi: 110
  pca_window_s: 6.4              # non-overlapping clips embedded for the Fig. PCA scatter
  pc_shift_std: 1.0              # move along PC1 / PC2 by this many standard deviations
  pc_demo_style: Neutral         # the neutral clip moved along PC1/PC2
  pc_demo_seconds: 10.0
previews:
  heldout: 2                     # held-out samples rendered side by side (GT | generated | mismatched)
  unseen: 1
  seconds: 8.0
  video:                         # as conf/render/default.yaml's keys of the same names
    fps: 30.0
    height: 360
    gif_fps: 10.0
    gif_width: 480
    gif_seconds: 6.0
# Speech sync on recorded human speech (pipeline/evaluation/real_speech.py): the heldout set's model generates
# for every clip in clips_dir with the first `split` take of each style as the example, `seeds` seeds from
# `seed`, from the training mean pose. Baseline (also for the held-out set): the clip's own onsets shifted
# circularly by every frame from min_shift_s to T - min_shift_s. clips_dir: null skips it.
real_speech:
  clips_dir: pipeline/assets/ljspeech   # 12 LJ Speech clips, public domain (README.md there)
  styles: [Neutral, Happy, Angry]
  split: heldout
  seed: 0
  seeds: 2
  min_shift_s: 0.5

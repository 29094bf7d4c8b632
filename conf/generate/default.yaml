# Generation options: the command `python -m pipeline.commands.generate key=value ...` (these keys bare,
# `generate=paper` for conf/generate/paper.yaml) and, under `generate`, the generate@<set> DVC stages
# (pipeline/stages/generate.py). The model's audio and pose feature settings come from its checkpoint.
# Paths are relative to the working directory.
checkpoint: models/all/checkpoint.pt
speech: null           # speech file (any format the audio layer reads, any length)
# Style: a BVH example clip, a saved embedding (.npy), a style label (needs a label table), or a
# list of them: several styles are blended by `weights`, or sequenced in time by `transitions`.
style: null
frames: null           # frame range "START STOP" of the style clip(s): one string, or a list (one per style)
weights: null          # blend weights, one per style (normalised to sum 1; default equal)
transitions: null      # seconds at which each style takes over (first 0): a schedule instead of a blend
blend_seconds: 1.0     # length of each smooth (smoothstep) transition
temperature: 1.0       # scale on the style posterior's sigma: 0 = its mean, larger = more random
latent_temperature: 1.0  # scale on a gesture-latent model's N(0, I) draws (model.gesture_latent); 0 = z of 0
seed: 1234
samples: 1             # sample k uses seed + k; with more than one, `_k` is added to the file names
first_pose: example    # example (the first style clip's first frame) | mean (training mean pose) | a BVH path
blend_in_seconds: 0.3  # fade out the jump from the first pose to the first generated frame over this (0: off)
# Foot locking after generation (pipeline/generation/foot_lock.py; not in the paper; on here, off in
# generate=paper). Where a foot is in ground contact (within contact_height cm of its lowest point, slower than
# contact_speed cm/s) its ankle is pinned and the leg reaches the pin by two-bone IK. First the root's horizontal
# wander slower than root_drift_s seconds is taken out (0: kept), so that the pins stay within reach; a pin is
# renewed (a small step, the foot raised by step_lift cm) only once the foot has drifted max_drift cm from it;
# pins are eased in and out over blend_s seconds. Offline only: the streaming server sends frames as they are made.
foot_lock:
  enabled: true
  contact_height: 5.0
  contact_speed: 30.0
  max_drift: 30.0
  blend_s: 0.2
  step_lift: 8.0
  root_drift_s: 6.0
  pin_at: mean         # where a pin stands: mean (the foot's mean position over it) | start (where contact began)
  ankle: hold          # hold: the foot keeps its world orientation over each contact, the hip taking the turn
                       # about the leg's axis | aim_toe: the ankle turns so the toe meets its own pin | free:
                       # the generated local ankle rotation
# Where the character looks (the decoder's gaze input, docs/features.md): `ahead` = a point
# features.gaze_distance straight ahead of the start; `first_pose` = the median look-at point of the clip that
# gives the first pose, as the authors' generation (straight ahead for the mean pose). Not in the paper.
gaze_target: ahead
pca:
  component: null      # principal component k (0-based) of the style embeddings to move along
  amount: 0.0          # by this many standard deviations
  bank: null           # embeddings to fit the PCA on: a label table .npz (default: the checkpoint's) or BVH clips
labels: null           # style-label table (default: style_labels.npz beside the checkpoint)
out: null              # output BVH; the WAV and the style embedding (.npy) are written beside it
batch: null            # CSV of jobs (columns of the authors' test__evaluation_example_based.csv)
out_dir: null          # folder for batch outputs (default: the CSV's folder)
min_style_frames: 128  # shorter examples miss slow style properties (docs/findings.md)
chunk_frames: 512      # frames per chunk of speech encoding and pose decoding (bounds memory)
precision: fp32        # weights of the per-frame recurrent matmuls: fp32 | bf16 | int8 (see benchmarks/generate.py)
precision_digits: 6    # decimals in the output BVH
device: cpu
threads: null         # torch intra-op threads for the CLI and stages (null: torch's default)
loop_threads: 1        # threads inside the per-frame loop (small matmuls; see benchmarks/generate.py); null: all
streams: null          # takes of one batch unrolled side by side, one thread each (null: torch's threads)
label_window: 512      # frames per training window when building the label table
# The DVC stages: python -m pipeline.stages.generate set=heldout|unseen
stage:
  workers: 2           # processes generating jobs side by side (the cores split between them; 1: in this one)
  seeds: 2             # seeds per (take, style example): seed, seed + 1, ...
  temperature: 1.0
  first_pose: mean     # evaluation starts every take from the training mean pose (docs/findings.md)
  style_max_frames: 1200  # longer style takes are cut to their central window (attention is quadratic)
  sets:
    heldout:
      model: all       # models/<model>/checkpoint.pt
      takes: heldout   # audio: every held-out take
      other_from: heldout  # the "other example" of the same style comes from held-out takes,
      other_fallback: train  # or, for a style with one held-out take, from its training takes (null: skip)
    unseen:
      model: no_oration
      takes: heldout
      only_style: ${data.unseen_style}  # audio: held-out takes of the unseen style only
      other_from: any  # every take of that style is unseen by this model
      other_fallback: null

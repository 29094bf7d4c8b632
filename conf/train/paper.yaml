# The paper's training setting (section 4; docs/authors.md, "Training"): RAdam 1e-4, x0.995 every 1000 iterations,
# batch 32 x 256 frames, style examples of 256-512 frames, +-10 % speed per batch, 120k iterations.
features_dir: ${paths.processed}/features
out_dir: ${paths.models}
variants:
  all: []
  no_oration: ["${data.unseen_style}"]
iters: 120000
batch_size: 32
window: 256
style_min: 256
style_max: 512
speed_aug: 0.1
other_start_prob: 0.0             # not in the paper; 0.5 is the prototype's fix for the posture shortcut
speech_aug: null                  # not in the paper: the speech features' channel augmentation (conf/train/ci.yaml)
temperature: 1.0
optimizer:
  lr: 1.0e-4
  eps: 1.0e-5
lr_decay: 0.995
lr_decay_every: 1000
loss:
  weights: {root_pos: 0.1, root_rot: 10.0, root_vel: 0.1, root_vrt: 5.0, lpos: 15.0, lrot: 15.0, lvel: 10.0,
            lvrt: 7.0, cpos: 0.1, crot: 3.0, cvel: 0.06, cvrt: 1.25, ldvl: 7.0, ldvt: 8.0, cdvl: 0.06,
            cdvt: 1.25, gaze: 10.0}
  divisor: 18.0
  std_match: 0.0                  # not in the paper
  std_match_reduce: dims
  energy_match: 0.0               # not in the paper
  energy_floor: 0.1
  foot_contact: 0.0               # not in the paper
  contact_height: 5.0
  contact_vspeed: 15.0
kl:
  max_weight: 0.2
  center: 7500
  growth: 0.005
precision: auto                   # bf16 autocast on CUDA, fp32 on CPU
device: auto
threads: 0
eval:
  batches: 8
  batch_size: 32
  seed: 4321
log_every: 50
checkpoint_every: 1000
progress: true
resume: false
prefetch: 4                       # batches drawn ahead on a background thread (pinned memory on CUDA)
jobs: 1                           # variants trained one after the other (one GPU, or all CPU threads, per run)

# Training (DVC stage `train`, one run per variant). This default trains the tiny model on the synthetic
# corpus in a few minutes on a 2-core CPU; conf/train/paper.yaml is the paper's setting.
features_dir: ${paths.processed}/features
out_dir: ${paths.models}          # writes <out_dir>/<variant>/
# Variants: styles removed from training. no_oration is the unseen-style experiment (paper section 5.1).
variants:
  all: []
  no_oration: ["${data.unseen_style}"]
iters: 600
batch_size: 16
window: 64                        # target window, frames
style_min: 128                    # style example length: even, uniform in [style_min, style_max], per batch
style_max: 192
speed_aug: 0.1                    # one speed factor per batch, uniform in [1 - a, 1 + a]
other_start_prob: 0.5             # first pose from another take (docs/findings.md: posture shortcut)
# Not in the paper: each window's speech bands shifted by a drawn smooth curve in dB (pipeline/data/speech_aug.py):
# a level in +-gain_db, a tilt of +-tilt_db from the lowest to the highest band, and eq_terms cosine ripples of
# +-eq_db each; the energy moves with the bands' amplitude norm (null: off); optional `masks` spans of up to
# `mask_bands` bands held at their window mean (SpecAugment; tried at 2 x 16, not kept). Three seeds of the
# no_oration model (README, issue 12): human-speech margin +0.082 / +0.081 / +0.077 against +0.071 / +0.058 / +0.014 without.
speech_aug: {gain_db: 3.0, tilt_db: 12.0, eq_db: 4.0, eq_terms: 3}
temperature: 1.0                  # scale on sigma when drawing the training embedding
optimizer:
  lr: 2.0e-3
  eps: 1.0e-5
# lr x lr_decay every lr_decay_every iterations. Here every iteration: 2e-3 at the start, 3.3e-4 at the last of
# 600 (README, issue 12: three seeds of the no_oration model, human-speech margin +0.117 / +0.086 / +0.140 against
# +0.082 / +0.081 / +0.077 at a constant 1e-3).
lr_decay: 0.997
lr_decay_every: 1
loss:
  # docs/authors.md, "Training" (the authors' weights); total = (sum of weighted terms + KL + std term) / divisor
  weights: {root_pos: 0.1, root_rot: 10.0, root_vel: 0.1, root_vrt: 5.0, lpos: 15.0, lrot: 15.0, lvel: 10.0,
            lvrt: 7.0, cpos: 0.1, crot: 3.0, cvel: 0.06, cvrt: 1.25, ldvl: 7.0, ldvt: 8.0, cdvl: 0.06,
            cdvt: 1.25, gaze: 10.0}
  divisor: 18.0
  # Weight of the per-window std-matching term (0 disables it). It is divided by `divisor` like the
  # other terms: 18 weighs it 1.0 on the scale of the final loss, as in docs/findings.md. At 1.0 it
  # contributed 1.4% of the loss, stayed flat in training, and sway following reached only 0.33.
  std_match: 18.0
  # How the std term averages its per-dim errors: dims (all 1131 dims alike) or blocks (within each pose block,
  # then over the six blocks, so the 3 root-velocity dims that carry body sway weigh as much as 225 joint ones).
  # Averaged over all dims, the root velocity was 3/1131 of the term and sway following stayed at 0.65-0.69.
  std_match_reduce: blocks
  # Weight of the per-window energy term (0 disables it): per joint, the RMS speed and acceleration of the
  # character-space positions over the window against the target's, relative (pipeline/model/losses.py,
  # energy_match). Divided by `divisor` like the other terms.
  energy_match: 0.0
  energy_floor: 0.1               # a joint's scale is at least this x the mean over joints (still feet)
  # Weight of the foot-contact term (not in the paper; 0 disables it): the mean predicted horizontal speed
  # (cm/s) of the foot joints over the frames where the target's feet are in ground contact, the contact
  # rule of evaluate.foot (pipeline/model/losses.py, foot_contact). Divided by `divisor` like the rest.
  foot_contact: 0.0
  contact_height: 5.0             # cm above the foot's lowest point in the window
  contact_vspeed: 15.0            # cm/s
  # KL weight of a gesture latent (model.gesture_latent; unused without one), constant from the first iteration:
  # annealed in late, the decoder would learn to lean on a latent that the prior then cannot supply. At 1.0 the latent
  # stayed unused (0.006 nats per dim); at 0.2 it carried 0.7, at 0.01 3 (README, issue 17).
  latent_kl: 0.2
kl:                               # weight = min(max_weight, logistic(growth * (iteration - center)))
  max_weight: 0.2
  center: 500
  growth: 0.01
precision: fp32                   # fp32, bf16 or auto (bf16 on CUDA): autocast of the model's forward pass
device: auto                      # auto (cuda if present), cpu or cuda
threads: 1                        # torch CPU threads (0: torch's default). One thread: on a busy 2-core
                                  # machine two threads contend and run up to 10x slower
eval:                             # held-out loss after training (style mean, temperature 0)
  batches: 4
  batch_size: 16
  seed: 4321
log_every: 10
checkpoint_every: 100
progress: true
resume: false
prefetch: 0                       # batches drawn ahead on a background thread (0: in the loop). On a 2-core CPU
                                  # the two variants' processes already use both cores
jobs: 2                           # variants trained side by side (`variant=all,no_oration`), one process each: each
                                  # trains on one thread, so on a 2-core CPU both take the time of one

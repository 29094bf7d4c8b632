# A small ZeroEGGS for CPU runs on the synthetic corpus (trains in a few minutes on 2 cores).
# Same architecture as model=zeggs, narrower layers and a one-layer GRU.
n_joints: 75
audio_dim: 81
speech:
  hidden_dim: 32
  output_dim: 32
  kernel_size: 31
  dropout: 0.1
style:
  hidden_dim: 128
  embedding_dim: 32
  heads: 2
  conv_dropout: 0.1
  attn_dropout: 0.1
  kernel_size: 3
  # Style-encoder input gaze set to 0 after normalisation (the authors zero it before: `raw`, see model=zeggs).
  # Nearly equivalent for a model trained from scratch (a constant input channel acts as a bias, except at the
  # example's two end frames, where the convolution pads with zeros); it matters for imported weights.
  gaze_zero: normalised
  # Not in the paper: mu gains a linear map of the example's mean input frame (zero at the start). Measured in a
  # 600-iteration no_oration run: Oration 130.3 cm against 128.8 without (README, issue 17): not kept.
  linear_skip: false
generator:
  hidden_dim: 192
  layers: 1
  init_hidden_dim: 192
  zero_init_output: true   # output layer starts at zero: the first predictions are the mean pose
  # Not in the paper: a linear path from the style embedding to the output. Without it the unseen style
  # (Oration) got the hand height of the highest training style at most (125 cm against 127.5), although
  # its embedding reads out higher (136.5 cm); with it, 130.8 cm (a 600-iteration no_oration run).
  style_skip: true
  # Not in the paper: the decoder works on poses less the style example's mean posture (lpos, ltxy) and adds
  # it back to its output (`ZeroEGGS.posture_offset`), so an unseen style's posture comes from its example.
  # Measured in a 600-iteration no_oration run: Oration's hands 170.5 cm against 171.5 ground truth (128.8
  # without), seed diversity 0.87 against 3.5 (README, issue 17).
  posture_anchor: true
# Not in the paper: a gesture latent, one `dim`-d vector per `chunk` frames (pipeline/model/gesture_latent.py), read
# from the target window in training (a KL term, train.loss.latent_kl, pulls it to N(0, I)) and drawn from N(0, I)
# per seed at generation, so that a seed can draw other gestures for the same speech and style. dim 0: off.
# Measured at dim 8, chunk 16, KL 0.01-1.0 (600-iteration no_oration runs, two seeds): held-out seed diversity
# at most 0.075 x GT against 0.028-0.044 without, beat and human-speech margins lower by up to 0.08 (README,
# issue 17): not kept. Offline only: streaming and the ONNX export refuse it.
gesture_latent: {dim: 0, chunk: 16, hidden: 64}

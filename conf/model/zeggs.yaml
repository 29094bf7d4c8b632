# ZeroEGGS v1 network (docs/authors.md, "Network"): 25,543,147 parameters for the 75-joint skeleton.
# n_joints and audio_dim set the pose (15J+9 in, 15J+6 out) and audio sizes for `pipeline.commands.summary`;
# training takes both from the features it reads (skeleton.json, audio.npy).
n_joints: 75
audio_dim: 81
speech:
  hidden_dim: 64
  output_dim: 64
  kernel_size: 31      # about 0.5 s of context each side at 60 fps
  dropout: 0.2
style:
  hidden_dim: 512      # first convolution's channels
  embedding_dim: 64    # D_e; the transformer works on 2 * D_e (mu and log sigma^2)
  heads: 4
  conv_dropout: 0.2
  attn_dropout: 0.1
  kernel_size: 3
  gaze_zero: raw       # the authors' order: raw gaze set to 0, then normalised (docs/features.md)
generator:
  hidden_dim: 1024     # GRU state
  layers: 2
  init_hidden_dim: 1024  # hidden-state initialiser
  style_skip: false    # the paper's decoder (see conf/model/tiny.yaml)
  posture_anchor: false   # the paper's decoder works relative to the training mean (see conf/model/tiny.yaml)
  zero_init_output: false   # PyTorch default init, as the authors

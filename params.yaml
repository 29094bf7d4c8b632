# Generated from conf/ by `python -m pipeline.commands.params`; do not edit by hand.
data:
  source: synthetic
  synthesize:
  - synthetic
  extract: []
  archive_dir: null
  archive: null
  extract_dir: null
  raw_dir: data/synthetic
  info_csv: data/synthetic/info.csv
  fps: 60
  unseen_style: Speech
  styles:
  - Agreement
  - Angry
  - Disagreement
  - Distracted
  - Flirty
  - Happy
  - Laughing
  - Neutral
  - Old
  - Pensive
  - Relaxed
  - Sad
  - Sarcastic
  - Scared
  - Sneaky
  - Speech
  - Still
  - Threatening
  - Tired
  heldout_takes: null
  max_audio_shortfall_s: 0.5
  max_offset_diff_cm: 0.001
synth:
  takes_per_style: 3
  heldout_per_style: 1
  take_seconds:
  - 22.0
  - 28.0
  sample_rate: 48000
  workers: 2
  voice: formant
  timing: events
  acoustic_onset:
    sample_rate: 16000
    hop_s: 0.01
    window_s:
    - -0.05
    - 0.1
    stroke_lag_s: 0.0
  speech:
    lead_in_s:
    - 0.4
    - 0.9
    lead_out_s:
    - 0.5
    - 1.0
    syllable_s:
    - 0.13
    - 0.23
    stress_lengthening: 1.35
    syllables_per_word:
    - 1
    - 3
    words_per_phrase:
    - 3
    - 8
    word_gap_s:
    - 0.02
    - 0.08
    pause_s:
    - 0.3
    - 0.8
    stress_prob: 0.8
    consonant_prob: 0.8
    consonant_s:
    - 0.035
    - 0.065
    consonant_band_hz:
    - 2500
    - 7000
    consonant_level: 0.35
    f0_hz:
    - 100
    - 220
    tract_scale:
    - 0.92
    - 1.1
    f0_declination: 0.18
    f0_stress_rise: 0.22
    f0_jitter: 0.02
    breath: 0.3
    stress_gain_db: 8.0
    level_sd_db: 1.0
    attack_s: 0.015
    release_s: 0.05
    level_dbfs: -20.0
    noise_floor_db: -65.0
    formant_bandwidth_hz:
    - 80
    - 110
    - 150
    vowels:
    - - 730
      - 1090
      - 2440
    - - 270
      - 2290
      - 3010
    - - 530
      - 1840
      - 2480
    - - 570
      - 840
      - 2410
    - - 300
      - 870
      - 2240
    - - 660
      - 1720
      - 2410
    - - 490
      - 1350
      - 1690
  espeak:
    voices:
    - en-us
    - en-us
    - en
    - en-gb-scotland
    - en-us-nyc
    - de
    - fr
    - es
    - it
    variants:
    - m1
    - m2
    - m3
    - m4
    - m7
    - f1
    - f4
    - klatt
    - klatt3
    rate_wpm:
    - 135
    - 205
    pitch:
    - 25
    - 75
    pitch_range:
    - 30
    - 90
    word_gap_10ms:
    - 0
    - 3
    words_per_sentence:
    - 4
    - 12
    comma_prob: 0.15
    lead_in_s:
    - 0.4
    - 0.9
    lead_out_s:
    - 0.5
    - 1.0
    pause_s:
    - 0.25
    - 0.7
    phrase_gap_s: 0.12
    level_dbfs: -20.0
  room:
    enabled: false
    source_rates:
    - 8000
    - 11025
    - 16000
    - 22050
    - 32000
    - 44100
    - 48000
    highpass_hz:
    - 40
    - 250
    lowpass_hz:
    - 3400
    - 20000
    reverb_prob: 0.7
    rt60_s:
    - 0.15
    - 0.8
    drr_db:
    - 0.0
    - 12.0
    snr_db:
    - 12.0
    - 40.0
    noise_alpha:
    - 0.0
    - 2.0
    level_dbfs:
    - -32.0
    - -14.0
  motion:
    stroke_lag_s: 0.017
    stroke_min_gap: 1.0
    loop_max_gap_s: 1.5
    prep_scale: 1.3
    loop_max_scale: 1.5
    loop_width: 1.0
    hit_ramp_s: 0.1
    hit_pause_s: 0.15
    rest_pause: 0.8
    other_hand: 0.3
    knee_reach: 0.98
    ankle_forward: -1.0
    toe_out: 8.0
    sway_fore_aft: 1.0
    spine_follow: 0.6
    chest_stroke: 2.5
    bob_stroke: 1.4
    pause_narrow_cm: 4.0
    wrist_stroke: 12.0
    idle_hand_cm: 1.2
    idle_spine_deg: 0.8
    idle_head_deg: 2.0
    idle_finger_deg: 9.0
    look_freq: 0.25
    finger_spread:
    - 0.0
    - 4.0
    - 9.0
    - 14.0
    finger_joint_weights:
    - 0.6
    - 1.0
    - 0.75
  jitter:
    hand_height: 2.0
    hand_spread: 2.5
    hand_forward: 2.0
    stroke_amp: 1.0
    stroke_dur: 0.02
    lean: 1.5
    head_pitch: 1.5
    sway_amp: 0.5
    sway_period: 0.08
    sway_yaw: 1.0
    bob: 0.1
    finger_curl: 3.0
    shrug: 1.0
  styles:
    default:
      hand_height: 108.0
      hand_spread: 34.0
      hand_forward: 22.0
      pause_drop: 8.0
      stroke_amp: 9.0
      stroke_dur: 0.34
      stroke_prob: 0.9
      stroke_dir:
      - 0.1
      - -0.8
      - 0.6
      two_hand: 0.4
      lean: 2.0
      head_pitch: 0.0
      head_roll: 0.0
      head_look: 4.0
      nod: 3.0
      shake: 0.0
      sway_amp: 5.0
      sway_period: 2.2
      sway_yaw: 10.0
      bob: 1.5
      idle_amp: 1.0
      idle_freq: 0.6
      finger_curl: 22.0
      finger_open: 12.0
      shrug: 0.0
      elbow_out: 0.5
      stance: 11.0
    Agreement:
      hand_height: 112.0
      hand_spread: 36.0
      hand_forward: 24.0
      stroke_dur: 0.32
      lean: 3.0
      head_pitch: 4.0
      nod: 9.0
      sway_amp: 4.0
      sway_period: 1.8
    Angry:
      hand_height: 118.0
      hand_spread: 44.0
      hand_forward: 28.0
      stroke_amp: 17.0
      stroke_dur: 0.22
      stroke_prob: 0.9
      stroke_dir:
      - 0.0
      - -1.0
      - 0.3
      two_hand: 0.6
      lean: 8.0
      head_pitch: -3.0
      sway_amp: 3.0
      sway_period: 1.6
      sway_yaw: 7.0
      finger_curl: 55.0
      finger_open: 0.0
      shrug: 4.0
      nod: 5.0
      idle_freq: 0.9
    Disagreement:
      hand_height: 110.0
      hand_spread: 48.0
      stroke_amp: 12.0
      stroke_dur: 0.3
      stroke_dir:
      - 0.9
      - -0.2
      - 0.3
      lean: -2.0
      shake: 6.0
      nod: 0.0
      sway_amp: 4.0
      sway_period: 2.0
      elbow_out: 0.7
    Distracted:
      hand_height: 100.0
      hand_spread: 30.0
      stroke_amp: 5.0
      stroke_dur: 0.4
      stroke_prob: 0.35
      head_look: 20.0
      idle_amp: 2.0
      idle_freq: 0.4
      sway_amp: 6.0
      sway_period: 2.6
      sway_yaw: 14.0
    Flirty:
      hand_height: 114.0
      hand_spread: 26.0
      stroke_amp: 7.0
      stroke_dur: 0.38
      lean: 0.0
      head_pitch: 3.0
      head_roll: 10.0
      sway_amp: 9.0
      sway_period: 2.0
      sway_yaw: 16.0
      bob: 2.0
      finger_curl: 15.0
      elbow_out: 0.3
    Happy:
      hand_height: 124.0
      hand_spread: 46.0
      hand_forward: 26.0
      stroke_amp: 13.0
      stroke_dur: 0.26
      stroke_prob: 0.85
      stroke_dir:
      - 0.3
      - 0.2
      - 0.9
      lean: -3.0
      head_pitch: -5.0
      sway_amp: 6.5
      sway_period: 1.4
      bob: 2.5
      finger_curl: 12.0
      finger_open: 18.0
    Laughing:
      hand_height: 104.0
      hand_spread: 40.0
      stroke_amp: 8.0
      stroke_dur: 0.25
      lean: 10.0
      head_pitch: -8.0
      nod: 6.0
      sway_amp: 5.0
      sway_period: 1.2
      bob: 3.0
      idle_amp: 1.5
      idle_freq: 1.5
    Neutral: {}
    Old:
      hand_height: 98.0
      hand_spread: 30.0
      hand_forward: 18.0
      stroke_amp: 6.0
      stroke_dur: 0.5
      stroke_prob: 0.5
      lean: 14.0
      head_pitch: 10.0
      sway_amp: 3.0
      sway_period: 2.6
      sway_yaw: 5.0
      bob: 0.8
      idle_amp: 1.3
      idle_freq: 2.0
      finger_curl: 35.0
      stance: 13.0
    Pensive:
      hand_height: 128.0
      hand_spread: 20.0
      hand_forward: 26.0
      stroke_amp: 4.0
      stroke_dur: 0.45
      stroke_prob: 0.3
      lean: 6.0
      head_pitch: 12.0
      head_roll: -4.0
      sway_amp: 2.0
      sway_period: 2.4
      finger_curl: 40.0
      finger_open: 5.0
      elbow_out: 0.2
    Relaxed:
      hand_height: 100.0
      hand_spread: 38.0
      stroke_amp: 8.0
      stroke_dur: 0.36
      lean: -4.0
      head_pitch: -2.0
      sway_amp: 7.5
      sway_period: 2.4
      sway_yaw: 14.0
      finger_curl: 18.0
    Sad:
      hand_height: 96.0
      hand_spread: 26.0
      hand_forward: 16.0
      stroke_amp: 4.0
      stroke_dur: 0.48
      stroke_prob: 0.4
      lean: 12.0
      head_pitch: 18.0
      nod: 2.0
      sway_amp: 2.5
      sway_period: 2.6
      sway_yaw: 5.0
      bob: 0.5
      shrug: -3.0
      finger_curl: 30.0
      elbow_out: 0.2
    Sarcastic:
      hand_height: 116.0
      hand_spread: 42.0
      stroke_amp: 10.0
      stroke_dur: 0.3
      stroke_dir:
      - 0.5
      - 0.3
      - 0.7
      lean: -5.0
      head_roll: 8.0
      sway_amp: 5.0
      sway_period: 2.0
      shrug: 6.0
    Scared:
      hand_height: 132.0
      hand_spread: 22.0
      hand_forward: 18.0
      stroke_amp: 5.0
      stroke_dur: 0.2
      stroke_prob: 0.6
      lean: 8.0
      head_pitch: 6.0
      shrug: 10.0
      idle_amp: 1.8
      idle_freq: 2.5
      sway_amp: 2.0
      sway_period: 1.3
      finger_curl: 45.0
      elbow_out: 0.2
    Sneaky:
      hand_height: 112.0
      hand_spread: 24.0
      hand_forward: 20.0
      stroke_amp: 5.0
      stroke_dur: 0.35
      stroke_prob: 0.5
      lean: 16.0
      head_pitch: -4.0
      head_look: 12.0
      sway_amp: 4.0
      sway_period: 2.2
      stance: 15.0
    Speech:
      hand_height: 172.0
      hand_spread: 56.0
      hand_forward: 30.0
      stroke_amp: 14.0
      stroke_dur: 0.3
      stroke_prob: 0.85
      stroke_dir:
      - 0.2
      - 0.5
      - 0.8
      two_hand: 0.8
      lean: -3.0
      head_pitch: -6.0
      sway_amp: 5.0
      sway_period: 2.0
      shrug: 8.0
      elbow_out: 0.8
      finger_curl: 10.0
    Still:
      hand_height: 100.0
      hand_spread: 32.0
      stroke_amp: 2.0
      stroke_dur: 0.4
      stroke_prob: 0.2
      head_look: 1.0
      nod: 1.0
      sway_amp: 0.6
      sway_period: 2.6
      sway_yaw: 1.5
      bob: 0.2
      idle_amp: 0.3
    Threatening:
      hand_height: 126.0
      hand_spread: 34.0
      hand_forward: 36.0
      stroke_amp: 14.0
      stroke_dur: 0.24
      stroke_prob: 0.8
      stroke_dir:
      - 0.0
      - -0.3
      - 1.0
      lean: 12.0
      head_pitch: -6.0
      sway_amp: 2.5
      sway_period: 1.8
      finger_curl: 60.0
      finger_open: 0.0
    Tired:
      hand_height: 97.0
      hand_spread: 30.0
      stroke_amp: 4.0
      stroke_dur: 0.55
      stroke_prob: 0.35
      lean: 10.0
      head_pitch: 14.0
      sway_amp: 4.0
      sway_period: 2.6
      bob: 0.8
      idle_freq: 0.4
      shrug: -2.0
audio:
  sample_rate: 16000
  loudness_lufs: -20.0
  n_fft: 800
  hop_length: 200
  n_mels: 80
  fmin: 20.0
  fmax: 7600.0
  min_amplitude: 1.25e-08
  db_range: 158.06
features:
  mirror: true
  speed_ratios: []
  stats_trim: 2
  spine_joint: Spine2
  head_joint: Head
  gaze_distance: 100.0
  workers: 2
  audio_std: per_dim
model:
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
    gaze_zero: normalised
    linear_skip: false
  generator:
    hidden_dim: 192
    layers: 1
    init_hidden_dim: 192
    zero_init_output: true
    style_skip: true
    posture_anchor: true
  gesture_latent:
    dim: 0
    chunk: 16
    hidden: 64
train:
  features_dir: data/processed/features
  out_dir: models
  variants:
    all: []
    no_oration:
    - Speech
  iters: 600
  batch_size: 16
  window: 64
  style_min: 128
  style_max: 192
  speed_aug: 0.1
  other_start_prob: 0.5
  speech_aug:
    gain_db: 3.0
    tilt_db: 12.0
    eq_db: 4.0
    eq_terms: 3
  temperature: 1.0
  optimizer:
    lr: 0.002
    eps: 1.0e-05
  lr_decay: 0.997
  lr_decay_every: 1
  loss:
    weights:
      root_pos: 0.1
      root_rot: 10.0
      root_vel: 0.1
      root_vrt: 5.0
      lpos: 15.0
      lrot: 15.0
      lvel: 10.0
      lvrt: 7.0
      cpos: 0.1
      crot: 3.0
      cvel: 0.06
      cvrt: 1.25
      ldvl: 7.0
      ldvt: 8.0
      cdvl: 0.06
      cdvt: 1.25
      gaze: 10.0
    divisor: 18.0
    std_match: 18.0
    std_match_reduce: blocks
    energy_match: 0.0
    energy_floor: 0.1
    foot_contact: 0.0
    contact_height: 5.0
    contact_vspeed: 15.0
    latent_kl: 0.2
  kl:
    max_weight: 0.2
    center: 500
    growth: 0.01
  precision: fp32
  device: auto
  threads: 1
  eval:
    batches: 4
    batch_size: 16
    seed: 4321
  log_every: 10
  checkpoint_every: 100
  progress: true
  resume: false
  prefetch: 0
  jobs: 2
generate:
  checkpoint: models/all/checkpoint.pt
  speech: null
  style: null
  frames: null
  weights: null
  transitions: null
  blend_seconds: 1.0
  temperature: 1.0
  latent_temperature: 1.0
  seed: 1234
  samples: 1
  first_pose: example
  blend_in_seconds: 0.3
  foot_lock:
    enabled: true
    contact_height: 5.0
    contact_speed: 30.0
    max_drift: 30.0
    blend_s: 0.2
    step_lift: 8.0
    root_drift_s: 6.0
    pin_at: mean
    ankle: hold
  gaze_target: ahead
  pca:
    component: null
    amount: 0.0
    bank: null
  labels: null
  out: null
  batch: null
  out_dir: null
  min_style_frames: 128
  chunk_frames: 512
  precision: fp32
  precision_digits: 6
  device: cpu
  threads: null
  loop_threads: 1
  streams: null
  label_window: 512
  stage:
    workers: 2
    seeds: 2
    temperature: 1.0
    first_pose: mean
    style_max_frames: 1200
    sets:
      heldout:
        model: all
        takes: heldout
        other_from: heldout
        other_fallback: train
      unseen:
        model: no_oration
        takes: heldout
        only_style: Speech
        other_from: any
        other_fallback: null
evaluate:
  sets:
  - heldout
  - unseen
  heldout_set: heldout
  unseen_set: unseen
  require_mean_first_pose: true
  fd:
    window: 30
    stride: 10
    frame_components: 16
  kinetic_segment_s: 2.0
  hist_bins: 50
  hist_upper_percentile: 99.5
  beat:
    sigma: 3.0
    smooth: 5.0
    onset_hop_s: 0.01
  foot:
    contact_height: 5.0
    contact_vspeed: 15.0
  style_probe:
    ridge_alpha: 1.0
    min_gt_corr: 0.7
  figures:
    dpi: 110
    pca_window_s: 6.4
    pc_shift_std: 1.0
    pc_demo_style: Neutral
    pc_demo_seconds: 10.0
  previews:
    heldout: 2
    unseen: 1
    seconds: 8.0
    video:
      fps: 30.0
      height: 360
      gif_fps: 10.0
      gif_width: 480
      gif_seconds: 6.0
  real_speech:
    clips_dir: pipeline/assets/ljspeech
    styles:
    - Neutral
    - Happy
    - Angry
    split: heldout
    seed: 0
    seeds: 2
    min_shift_s: 0.5
stats:
  analysis:
    normality_alpha: 0.05
    sphericity_alpha: 0.05
    sphericity_correction: when_violated
    p_adjust: tukey
    incomplete: exclude
    rank_digits: 8
    system_order:
    - GT
    - MM
    - ZEGGS
    - MG
    style_order:
    - Happy
    - Sad
    - Relaxed
    - Old
    - Angry
    - Speech
    studies_short:
      naturalness: Nat.
      appropriateness: Appr.
      style: Style
  simulate:
    seed: 20230502
    scale:
    - 0
    - 100
    systems:
    - GT
    - MM
    - ZEGGS
    - MG
    styles:
    - Happy
    - Sad
    - Relaxed
    - Old
    - Angry
    - Speech
    pages: 12
    samples_per_style: 2
    two_factor_studies:
    - style
    runs:
    - study: naturalness
      dataset: ours
      participants: 22
    - study: appropriateness
      dataset: ours
      participants: 22
    - study: style
      dataset: ours
      participants: 22
    - study: naturalness
      dataset: TSG
      participants: 22
    - study: appropriateness
      dataset: TSG
      participants: 22
    - study: style
      dataset: TSG
      participants: 21
    variance:
      participant: 0.35
      page: 0.05
      participant_system: 0.08
      residual: 0.52
    style_shift:
      ZEGGS:
        Happy: -25
        Sad: 5
        Relaxed: 5
        Old: 5
        Angry: 5
        Speech: 5
      GT:
        Sad: 4
        Old: -4
      MG:
        Relaxed: 5
        Angry: -5
    targets:
      naturalness:
        ours:
          GT:
          - 74.0
          - 18.0
          MM:
          - 54.0
          - 22.0
          ZEGGS:
          - 56.3
          - 22.2
          MG:
          - 11.8
          - 12.2
        TSG:
          GT:
          - 70.0
          - 19.0
          MM:
          - 45.0
          - 20.0
          ZEGGS:
          - 36.7
          - 18.4
          MG:
          - 32.7
          - 21.0
      appropriateness:
        ours:
          GT:
          - 71.0
          - 19.0
          MM:
          - 38.0
          - 21.0
          ZEGGS:
          - 48.9
          - 20.3
          MG:
          - 7.8
          - 9.6
        TSG:
          GT:
          - 68.0
          - 20.0
          MM:
          - 35.0
          - 21.0
          ZEGGS:
          - 38.3
          - 23.3
          MG:
          - 32.2
          - 20.6
      style:
        ours:
          GT:
          - 75.0
          - 20.0
          MM:
          - 14.0
          - 16.0
          ZEGGS:
          - 58.1
          - 25.9
          MG:
          - 12.9
          - 16.1
        TSG:
          GT:
          - 72.0
          - 21.0
          MM:
          - 20.0
          - 18.0
          ZEGGS:
          - 61.9
          - 23.3
          MG:
          - 19.8
          - 18.0
    tolerance: 2.0
limits:
  max_file_mb:
    bvh: 256
    audio: 1024
    csv: 64
    json: 16
    npz: 256
    checkpoint: 4096
    params: 4
  max_audio_minutes: 120
  max_override_chars: 4096
seed: 1234
paths:
  raw: data/raw
  synthetic: data/synthetic
  processed: data/processed
  models: models
  outputs: outputs
  reports: reports
  ratings: data/ratings
  scratch: /dev/shm
  scratch_min_free_mb: 2048

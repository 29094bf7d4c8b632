# The synthetic corpus (`synthesize` stage, pipeline/data/synthetic.py): the CI default.
# All 19 styles x 3 takes of 22-28 s (about 24 minutes of audio); the last take of every style is held out.
# Lengths in cm, angles in degrees, times in seconds, frequencies in Hz.
takes_per_style: 3
heldout_per_style: 1
take_seconds: [22.0, 28.0]
sample_rate: 48000
workers: 2                         # processes synthesizing takes side by side (each take has its own seeded streams)
# Who speaks the corpus: `formant` (pipeline/data/speech_synth.py, a source-filter voice of its own plan) or
# `espeak` (pipeline/data/espeak.py, the espeak-ng engine timed by its word and phoneme events).
voice: formant
# What the gestures are timed to: `events`, the voice's own syllable onsets (its plan, or espeak's phoneme
# events), or `acoustic`, the onset that librosa's detector hears in each syllable of the recorded take (after
# the room): the detector and settings the evaluate stage scores beats against (evaluate.beat.onset_hop_s,
# audio.sample_rate), so that a stroke sits where an onset is heard, as it can be found in any voice.
timing: events
acoustic_onset:
  sample_rate: 16000
  hop_s: 0.01
  window_s: [-0.05, 0.1]           # from this before the syllable's start to this after its vowel starts
  stroke_lag_s: 0.0                # heard onset -> stroke hit (replaces motion.stroke_lag_s: the onset is heard)

# Speech of the formant voice (pipeline/data/speech_synth.py). Speaker and text are drawn per take, independently of the style,
# so that the style of a take can only be learnt from its motion (the style example), not from its audio.
speech:
  lead_in_s: [0.4, 0.9]
  lead_out_s: [0.5, 1.0]
  syllable_s: [0.13, 0.23]
  stress_lengthening: 1.35
  syllables_per_word: [1, 3]
  words_per_phrase: [3, 8]
  word_gap_s: [0.02, 0.08]
  pause_s: [0.3, 0.8]
  stress_prob: 0.8                 # chance that a word carries a stressed syllable
  consonant_prob: 0.8
  consonant_s: [0.035, 0.065]
  consonant_band_hz: [2500, 7000]
  consonant_level: 0.35
  f0_hz: [100, 220]                # speaker base pitch (per take)
  tract_scale: [0.92, 1.1]         # formant scale (vocal tract length, per take)
  f0_declination: 0.18             # relative pitch fall over a phrase
  f0_stress_rise: 0.22             # relative pitch rise on a stressed syllable
  f0_jitter: 0.02
  breath: 0.3
  stress_gain_db: 8.0
  level_sd_db: 1.0
  attack_s: 0.015
  release_s: 0.05
  level_dbfs: -20.0
  noise_floor_db: -65.0
  formant_bandwidth_hz: [80, 110, 150]
  # F1, F2, F3 of a few vowels (the classic averages for adult speakers).
  vowels: [[730, 1090, 2440], [270, 2290, 3010], [530, 1840, 2480], [570, 840, 2410], [300, 870, 2240],
           [660, 1720, 2410], [490, 1350, 1690]]

# The espeak-ng voice (pipeline/data/espeak.py): per take a voice (language; its words come from
# pipeline/assets/words/<language>.txt) and a variant, prosody in espeak's units, and sentences of random words.
espeak:
  voices: [en-us, en-us, en, en-gb-scotland, en-us-nyc, de, fr, es, it]   # English drawn 5 times in 9
  variants: [m1, m2, m3, m4, m7, f1, f4, klatt, klatt3]   # f2, f3, f5 differ between runs: not used
  rate_wpm: [135, 205]             # words per minute
  pitch: [25, 75]                  # 0-100 (base pitch)
  pitch_range: [30, 90]            # 0-100 (intonation range)
  word_gap_10ms: [0, 3]            # extra pause between words, in 10 ms units
  words_per_sentence: [4, 12]
  comma_prob: 0.15                 # a comma after a word (espeak pauses there)
  lead_in_s: [0.4, 0.9]
  lead_out_s: [0.5, 1.0]
  pause_s: [0.25, 0.7]             # silence added between sentences
  phrase_gap_s: 0.12               # a gap this long between two words ends a phrase
  level_dbfs: -20.0                # active-speech RMS before the room

# What a microphone and a room add (pipeline/data/room.py), drawn per take; any voice.
room:
  enabled: false
  source_rates: [8000, 11025, 16000, 22050, 32000, 44100, 48000]   # recorded at this rate, then resampled
  highpass_hz: [40, 250]           # microphone band: 2nd-order Butterworth corners
  lowpass_hz: [3400, 20000]        # (capped at 0.45 x the source rate)
  reverb_prob: 0.7                 # chance of a room; else close-talking, dry
  rt60_s: [0.15, 0.8]              # reverberation time
  drr_db: [0.0, 12.0]              # direct-to-reverberant energy ratio
  snr_db: [12.0, 40.0]             # background noise below the active speech
  noise_alpha: [0.0, 2.0]          # noise colour, 1/f^alpha (0 white, 1 pink, 2 brown)
  level_dbfs: [-32.0, -14.0]       # recording level of the active speech

# Motion (pipeline/data/synthetic.py), the same for every style.
motion:
  # Stressed syllable onset -> stroke hit (a hand-speed minimum). At 0.05 (about a consonant) the hits sat 33 ms
  # after the onsets librosa detects, and the model learnt that lag (67 ms late on human speech:
  # benchmarks/beat_lag.py); at 0.017 they sit on them (README, issue 12).
  stroke_lag_s: 0.017
  stroke_min_gap: 1.0       # a stressed syllable sooner than this x stroke_dur after the last hit gets no stroke
  loop_max_gap_s: 1.5       # hits of one phrase at most this far apart are joined by a loop (else: rest between)
  prep_scale: 1.3           # preparation from rest and return to rest take this x stroke_dur
  loop_max_scale: 1.5       # loops run at the stroke speed, so longer gaps make larger loops, up to this x amp/2
  loop_width: 1.0           # width of the loop across the stroke direction, relative to its length
  hit_ramp_s: 0.1           # the hands leave and reach every hit over this long (same shape for every stroke)
  hit_pause_s: 0.15         # background motion (sway, idle) slows to a stop within this of every hit
  rest_pause: 0.8           # ... and to a stop at the hands' rest between runs, over this x the time around it
  other_hand: 0.3           # a one-handed stroke moves the other hand this much
  knee_reach: 0.98          # standing hip-to-ankle distance / leg length (knees never lock straight)
  ankle_forward: -1.0
  toe_out: 8.0
  sway_fore_aft: 1.0        # fore-aft sway amplitude relative to the lateral one
  spine_follow: 0.6         # fraction of the hips' sway roll the spine takes back (keeps the head over the feet)
  chest_stroke: 2.5         # chest pitch at a hit (and roll along the loop), per 10 cm of stroke amplitude
  bob_stroke: 1.4           # hips dip at a hit (and sway fore-aft along the loop), relative to `bob`
  pause_narrow_cm: 4.0      # hands come closer together at rest
  wrist_stroke: 12.0        # wrist flexion at a hit
  idle_hand_cm: 1.2         # idle motion at idle_amp 1
  idle_spine_deg: 0.8
  idle_head_deg: 2.0
  idle_finger_deg: 9.0
  look_freq: 0.25           # head look-around (head_look) frequency
  finger_spread: [0.0, 4.0, 9.0, 14.0]   # extra curl of index, middle, ring, pinky over the finger_curl
  finger_joint_weights: [0.6, 1.0, 0.75]  # curl shared over the three finger joints

# Per-take variation: standard deviation of each style parameter around the style's value.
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

# Style parameters. `default` holds every parameter; each style lists what differs.
#  hand_height  wrist height above the ground at the hold position while speaking
#  hand_spread  distance between the wrists;   hand_forward: wrists in front of the chest
#  pause_drop   how much lower the hands rest during pauses
#  stroke_amp/dur/prob/dir  beat strokes on stressed syllables: size (cm; the loop is this across), duration
#               (s; a loop of stroke_amp takes 2 x stroke_dur), chance, direction into the hit [out, up, fwd]
#  two_hand     chance that a stroke uses both hands (else one, either side)
#  lean / head_pitch / head_roll  posture: forward lean of the spine, head down, head tilt
#  head_look    slow random looking around (yaw);  nod / shake: head pitch / yaw per stroke
#  sway_amp/period/yaw  lateral body sway (cm), its period (s, short enough for a 4 s example), hip yaw (deg)
#  bob          vertical bounce (at twice the sway rate);  idle_amp/freq: idle motion scale and rate
#  finger_curl  resting finger flexion;  finger_open: fingers open at a hit
#  shrug        clavicle lift;  elbow_out: elbows away from the body;  stance: half distance between the feet
styles:
  default:
    hand_height: 108.0
    hand_spread: 34.0
    hand_forward: 22.0
    pause_drop: 8.0
    stroke_amp: 9.0
    stroke_dur: 0.34
    stroke_prob: 0.9
    stroke_dir: [0.1, -0.8, 0.6]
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
  Agreement: {hand_height: 112.0, hand_spread: 36.0, hand_forward: 24.0, stroke_dur: 0.32, lean: 3.0,
              head_pitch: 4.0, nod: 9.0, sway_amp: 4.0, sway_period: 1.8}
  Angry: {hand_height: 118.0, hand_spread: 44.0, hand_forward: 28.0, stroke_amp: 17.0, stroke_dur: 0.22,
          stroke_prob: 0.9, stroke_dir: [0.0, -1.0, 0.3], two_hand: 0.6, lean: 8.0, head_pitch: -3.0,
          sway_amp: 3.0, sway_period: 1.6, sway_yaw: 7.0, finger_curl: 55.0, finger_open: 0.0, shrug: 4.0,
          nod: 5.0, idle_freq: 0.9}
  Disagreement: {hand_height: 110.0, hand_spread: 48.0, stroke_amp: 12.0, stroke_dur: 0.3,
                 stroke_dir: [0.9, -0.2, 0.3], lean: -2.0, shake: 6.0, nod: 0.0, sway_amp: 4.0,
                 sway_period: 2.0, elbow_out: 0.7}
  Distracted: {hand_height: 100.0, hand_spread: 30.0, stroke_amp: 5.0, stroke_dur: 0.4, stroke_prob: 0.35,
               head_look: 20.0, idle_amp: 2.0, idle_freq: 0.4, sway_amp: 6.0, sway_period: 2.6, sway_yaw: 14.0}
  Flirty: {hand_height: 114.0, hand_spread: 26.0, stroke_amp: 7.0, stroke_dur: 0.38, lean: 0.0,
           head_pitch: 3.0, head_roll: 10.0, sway_amp: 9.0, sway_period: 2.0, sway_yaw: 16.0, bob: 2.0,
           finger_curl: 15.0, elbow_out: 0.3}
  Happy: {hand_height: 124.0, hand_spread: 46.0, hand_forward: 26.0, stroke_amp: 13.0, stroke_dur: 0.26,
          stroke_prob: 0.85, stroke_dir: [0.3, 0.2, 0.9], lean: -3.0, head_pitch: -5.0, sway_amp: 6.5,
          sway_period: 1.4, bob: 2.5, finger_curl: 12.0, finger_open: 18.0}
  Laughing: {hand_height: 104.0, hand_spread: 40.0, stroke_amp: 8.0, stroke_dur: 0.25, lean: 10.0,
             head_pitch: -8.0, nod: 6.0, sway_amp: 5.0, sway_period: 1.2, bob: 3.0, idle_amp: 1.5,
             idle_freq: 1.5}
  Neutral: {}
  Old: {hand_height: 98.0, hand_spread: 30.0, hand_forward: 18.0, stroke_amp: 6.0, stroke_dur: 0.5,
        stroke_prob: 0.5, lean: 14.0, head_pitch: 10.0, sway_amp: 3.0, sway_period: 2.6, sway_yaw: 5.0,
        bob: 0.8, idle_amp: 1.3, idle_freq: 2.0, finger_curl: 35.0, stance: 13.0}
  Pensive: {hand_height: 128.0, hand_spread: 20.0, hand_forward: 26.0, stroke_amp: 4.0, stroke_dur: 0.45,
            stroke_prob: 0.3, lean: 6.0, head_pitch: 12.0, head_roll: -4.0, sway_amp: 2.0, sway_period: 2.4,
            finger_curl: 40.0, finger_open: 5.0, elbow_out: 0.2}
  Relaxed: {hand_height: 100.0, hand_spread: 38.0, stroke_amp: 8.0, stroke_dur: 0.36, lean: -4.0,
            head_pitch: -2.0, sway_amp: 7.5, sway_period: 2.4, sway_yaw: 14.0, finger_curl: 18.0}
  Sad: {hand_height: 96.0, hand_spread: 26.0, hand_forward: 16.0, stroke_amp: 4.0, stroke_dur: 0.48,
        stroke_prob: 0.4, lean: 12.0, head_pitch: 18.0, nod: 2.0, sway_amp: 2.5, sway_period: 2.6,
        sway_yaw: 5.0, bob: 0.5, shrug: -3.0, finger_curl: 30.0, elbow_out: 0.2}
  Sarcastic: {hand_height: 116.0, hand_spread: 42.0, stroke_amp: 10.0, stroke_dur: 0.3,
              stroke_dir: [0.5, 0.3, 0.7], lean: -5.0, head_roll: 8.0, sway_amp: 5.0, sway_period: 2.0,
              shrug: 6.0}
  Scared: {hand_height: 132.0, hand_spread: 22.0, hand_forward: 18.0, stroke_amp: 5.0, stroke_dur: 0.2,
           stroke_prob: 0.6, lean: 8.0, head_pitch: 6.0, shrug: 10.0, idle_amp: 1.8, idle_freq: 2.5,
           sway_amp: 2.0, sway_period: 1.3, finger_curl: 45.0, elbow_out: 0.2}
  Sneaky: {hand_height: 112.0, hand_spread: 24.0, hand_forward: 20.0, stroke_amp: 5.0, stroke_dur: 0.35,
           stroke_prob: 0.5, lean: 16.0, head_pitch: -4.0, head_look: 12.0, sway_amp: 4.0, sway_period: 2.2,
           stance: 15.0}
  Speech: {hand_height: 172.0, hand_spread: 56.0, hand_forward: 30.0, stroke_amp: 14.0, stroke_dur: 0.3,
           stroke_prob: 0.85, stroke_dir: [0.2, 0.5, 0.8], two_hand: 0.8, lean: -3.0, head_pitch: -6.0,
           sway_amp: 5.0, sway_period: 2.0, shrug: 8.0, elbow_out: 0.8, finger_curl: 10.0}
  Still: {hand_height: 100.0, hand_spread: 32.0, stroke_amp: 2.0, stroke_dur: 0.4, stroke_prob: 0.2,
          head_look: 1.0, nod: 1.0, sway_amp: 0.6, sway_period: 2.6, sway_yaw: 1.5, bob: 0.2, idle_amp: 0.3}
  Threatening: {hand_height: 126.0, hand_spread: 34.0, hand_forward: 36.0, stroke_amp: 14.0, stroke_dur: 0.24,
                stroke_prob: 0.8, stroke_dir: [0.0, -0.3, 1.0], lean: 12.0, head_pitch: -6.0, sway_amp: 2.5,
                sway_period: 1.8, finger_curl: 60.0, finger_open: 0.0}
  Tired: {hand_height: 97.0, hand_spread: 30.0, stroke_amp: 4.0, stroke_dur: 0.55, stroke_prob: 0.35,
          lean: 10.0, head_pitch: 14.0, sway_amp: 4.0, sway_period: 2.6, bob: 0.8, idle_freq: 0.4,
          shrug: -2.0}

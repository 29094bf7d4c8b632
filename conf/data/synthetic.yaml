# The generated corpus in the real dataset's layout (the default, runs on a CPU in CI).
source: synthetic
# DVC `foreach` lists: the `synthesize` stage runs for this corpus (writing only paths.synthetic); no archive
# to extract.
synthesize: [synthetic]
extract: []
archive_dir: null
archive: null
extract_dir: null
raw_dir: ${paths.synthetic}
info_csv: ${paths.synthetic}/info.csv
fps: 60
# Style whose takes the `no_oration` model never sees (the paper's Oration).
unseen_style: Speech
# The dataset's 19 style labels, in a fixed (sorted) order; `Speech` is the paper's Oration.
styles: [Agreement, Angry, Disagreement, Distracted, Flirty, Happy, Laughing, Neutral, Old, Pensive, Relaxed, Sad, Sarcastic, Scared, Sneaky, Speech, Still, Threatening, Tired]
# Held-out takes: null follows info.csv's validation flags.
heldout_takes: null
# Ingest checks: how much shorter a WAV may be than its motion, and how far bone offsets may differ between takes.
max_audio_shortfall_s: 0.5
max_offset_diff_cm: 0.001

# The generated corpus in the real dataset's layout (the default, runs on a CPU in CI).
source: synthetic
raw_dir: data/raw/synthetic
info_csv: data/raw/synthetic/info.csv
# The released split zip (Zeggs_data.zip + .z01 + .z02); unused for the synthetic corpus.
zip: null
fps: 60
# Style whose takes the `no_oration` model never sees (the paper's Oration).
unseen_style: Speech
# The dataset's 19 style labels, in a fixed (sorted) order; `Speech` is the paper's Oration.
styles: [Agreement, Angry, Disagreement, Distracted, Flirty, Happy, Laughing, Neutral, Old, Pensive, Relaxed, Sad, Sarcastic, Scared, Sneaky, Speech, Still, Threatening, Tired]
# Ingest checks: how much shorter a WAV may be than its motion, and how far bone offsets may differ between takes.
max_audio_shortfall_s: 0.5
max_offset_diff_cm: 0.001

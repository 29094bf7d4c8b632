# The real ZEGGS dataset: point raw_dir at its `clean/` folder (or set `zip` to Zeggs_data.zip).
source: zeggs
raw_dir: data/raw/zeggs/clean
info_csv: data/raw/zeggs/info.csv
zip: null
fps: 60
unseen_style: Speech
# The dataset's 19 style labels, in a fixed (sorted) order; `Speech` is the paper's Oration.
styles: [Agreement, Angry, Disagreement, Distracted, Flirty, Happy, Laughing, Neutral, Old, Pensive, Relaxed, Sad, Sarcastic, Scared, Sneaky, Speech, Still, Threatening, Tired]
# Ingest checks: how much shorter a WAV may be than its motion, and how far bone offsets may differ between takes.
max_audio_shortfall_s: 0.5
max_offset_diff_cm: 0.001

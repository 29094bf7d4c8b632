# The real ZEGGS dataset as released: data/raw/zeggs/ holds the split archive Zeggs_data.zip (+ .z01, .z02)
# and info.csv. The `extract@zeggs` stage extracts the archive's clean/ folder into data/extracted/zeggs/clean
# (the raw folder itself is never written). Already extracted? `data=zeggs_clean` reads data/raw/zeggs/clean.
source: zeggs
synthesize: []                   # DVC `foreach` lists: no synthetic corpus; one archive to extract
extract: [zeggs]
archive_dir: data/raw/zeggs           # the split archive's parts (all of them are the extract stage's deps)
archive: ${data.archive_dir}/Zeggs_data.zip
extract_dir: data/extracted/zeggs/clean
raw_dir: data/extracted/zeggs/clean
info_csv: data/raw/zeggs/info.csv
fps: 60
unseen_style: Speech
# The dataset's 19 style labels, in a fixed (sorted) order; `Speech` is the paper's Oration.
styles: [Agreement, Angry, Disagreement, Distracted, Flirty, Happy, Laughing, Neutral, Old, Pensive, Relaxed, Sad, Sarcastic, Scared, Sneaky, Speech, Still, Threatening, Tired]
# The authors' v1 held-out takes (one per style), read from the ranges of their released v1 statistics
# (pipeline/data/splits.py; tests/data/test_splits.py checks this list against them). info.csv instead
# marks all three Speech takes validation=TRUE, which would leave Oration out of `all` as well; v1 trained
# on 065_Speech_0 and 066_Speech_1. null follows info.csv's flags.
heldout_takes: [005_Neutral_4, 010_Sad_4, 015_Happy_4, 020_Relaxed_4, 025_Old_4, 029_Angry_3, 033_Agreement_2,
                035_Disagreement_2, 038_Flirty_2, 041_Pensive_2, 044_Scared_2, 047_Distracted_2, 050_Sarcastic_2,
                053_Threatening_2, 056_Still_2, 058_Laughing_1, 061_Sneaky_2, 064_Tired_2, 067_Speech_2]
# Ingest checks: how much shorter a WAV may be than its motion, and how far bone offsets may differ between
# takes. The release's two capture sessions calibrated the actress's skeleton separately: its statistics
# imply bone lengths differing by up to about 0.5 cm, so takes keep their own offsets within this tolerance.
max_audio_shortfall_s: 0.5
max_offset_diff_cm: 1.0
# `python -m pipeline.data.replica OUT`: a stand-in of the release from the synthetic generator (every take,
# a few seconds long; session 2's bones longer than session 1's by up to session_offset_cm).
replica:
  take_seconds: [4.0, 5.0]
  session_offset_cm: 0.5

# Bounds on what the readers of user input accept (docs/ARCHITECTURE.md, "Errors and faults"). A file or
# string beyond them is refused with a one-line error naming it, before it is read, instead of exhausting the
# memory of a shared node or hanging a stage. They are far above real data: raise them for a bigger corpus.
max_file_mb:
  bvh: 256          # a BVH take or style example (a ZEGGS take: about 15 MB for 2 minutes at 60 fps)
  audio: 1024       # one audio file, any container (a 2-minute 16-bit 48 kHz WAV: 11 MB)
  csv: 64           # ratings, info.csv, a batch CSV, the stages' manifests (the real info.csv: 25 kB)
  json: 16          # the authors' options.json / data_definition.json, a synthetic corpus's parameters
  npz: 256          # normalisation statistics (the authors' stats.npz: 20 kB)
  checkpoint: 4096  # a checkpoint or one of the authors' pickled modules (ours at paper size: 100 MB)
  params: 4         # params.yaml
max_audio_minutes: 120    # decoded length of one audio file (a compressed file's header may claim days)
max_override_chars: 4096  # one key=value override on a command line

# The real ZEGGS dataset already extracted: data/raw/zeggs/clean/ (the release's BVH/WAV takes) and
# data/raw/zeggs/info.csv. Everything else as data=zeggs; nothing is extracted.
defaults:
  - zeggs
  - _self_
extract: []
archive_dir: null
archive: null
extract_dir: null
raw_dir: data/raw/zeggs/clean

# The real ZEGGS dataset: point raw_dir at its `clean/` folder (or set `zip` to Zeggs_data.zip).
source: zeggs
raw_dir: data/raw/zeggs/clean
info_csv: data/raw/zeggs/info.csv
zip: null
fps: 60
unseen_style: Speech

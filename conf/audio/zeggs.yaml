# Speech features as the authors computed them (docs/features.md).
sample_rate: 16000
loudness_lufs: -20.0
n_fft: 800
hop_length: 200
n_mels: 80
fmin: 20.0
fmax: 7600.0
min_amplitude: 1.25e-8
db_range: 158.06

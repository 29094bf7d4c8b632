"""ZeroEGGS reproduction: data, model, training, generation and evaluation pipeline."""

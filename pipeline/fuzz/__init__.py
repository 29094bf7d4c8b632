"""Fuzzing of every reader of user input: mutations, targets, and the long-running fuzzer
(`python -m pipeline.fuzz`)."""

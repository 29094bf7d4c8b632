"""The ZeroEGGS network (speech encoder, style encoder, gesture generator), its losses and the training loop."""

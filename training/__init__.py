"""Training code for IIW's learned detectors (the neural ones need the `train` extra); never imported at run time."""

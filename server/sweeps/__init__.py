"""Light sweeps on disk: `iiw sample-sweep` writes a sample sweep for `iiw detect --sweep`."""

"""The figures (the only layer that imports matplotlib)."""

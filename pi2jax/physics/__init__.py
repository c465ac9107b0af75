"""MuJoCo: the MJX step, one roll-out, model files."""

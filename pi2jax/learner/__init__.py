"""A task, its plans, the optimizer and the iteration, whole runs."""

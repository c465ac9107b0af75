"""What a run writes and reads: checkpoints, policies, run directories, records."""

"""Using a plan: receding horizon (with checkpoints) and playback on a finer simulation."""

"""A run's figures, drawn by a child process from the results on disk."""

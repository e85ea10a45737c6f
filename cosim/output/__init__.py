"""What a run writes: its run folder, results.csv / results.arrow and summary.json, read back."""

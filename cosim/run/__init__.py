"""One run: its set-up (the task built once), its lifetime, the caches of what it derives."""

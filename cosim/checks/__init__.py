"""The checks before and after a run: the stability check and the verdict on the requirements."""

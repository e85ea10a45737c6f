"""Many runs: comparisons, parameter sweeps (Dask) and suites of random certified tasks."""

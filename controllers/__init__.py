"""Control laws for redundant planar arms (eqs. 7–17 of the paper), by registry
(controllers/registry.py)."""

"""Analytic planners: ADMM trajectory optimizer (Ch. 3-4)."""

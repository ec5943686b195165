"""Defender studies (Ch. 6 experiments, run-time security); the defender policies themselves
live in :mod:`secenv.defenders`."""

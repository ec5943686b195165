"""Defender policies: distributed task assignment (Sec. 6.4)."""

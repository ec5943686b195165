"""Defender policies: online-task eligibility (Sec. 6.3), distributed task assignment (6.4)."""

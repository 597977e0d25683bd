"""Adaptive unknown-input observer (Eqs. 7-13) with fault estimation laws (Eqs. 20-21)."""

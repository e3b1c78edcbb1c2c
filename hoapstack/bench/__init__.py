"""Measurement code behind ``hoapstack bench ...``: figures are printed, never asserted."""

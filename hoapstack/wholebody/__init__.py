"""Whole-body CoM/ZMP control of the HOAP-2 in double support (the paper, sections 1-3)."""

"""Robustness of a learned policy to a robot that is not the model (``hoapstack robustness``).

- :mod:`.study`: every plant-error preset x runs, fall rate and momentum ratio per preset;
- :mod:`.figure`: the table and the PNG.

See ``docs/robustness.md``.
"""

"""Reading recordings back: the ``hoapstack log`` tools.

- :mod:`.reader`: streams a file's records, one-line errors for bad files;
- :mod:`.info`: channels, counts, rates, gaps, metadata;
- :mod:`.recover`: the intact part of a killed recording as a new indexed file;
- :mod:`.export`: arrays (``.npz``); :mod:`.plot`: CoM, ZMP and joint tracking (PNG).
"""

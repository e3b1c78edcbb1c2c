"""``hoapstack replay``: a recording's inputs run again, three ways.

- :mod:`.controller`: a fresh whole-body controller on the recorded frames and references,
  compared with the recorded targets (``--mode controller``; exactly 0 for this version);
- :mod:`.sim`: the recorded targets into DART, open loop (``--mode sim``);
- :mod:`.republish`: the recorded messages on Zenoh at their timing (``--mode republish``).

See ``docs/recording.md``.
"""

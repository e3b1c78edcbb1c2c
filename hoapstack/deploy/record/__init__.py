"""MCAP recording of a run and the tools that read recordings back (``hoapstack log``).

- :mod:`.recorder`: :class:`~.recorder.Recorder`, what the control loop calls each tick;
- :mod:`.ring`, :mod:`.worker`, :mod:`.sink`: the shared-memory ring, the encoding
  child process and the MCAP file;
- :mod:`.log_messages`, :mod:`.layout`, :mod:`.channels`, :mod:`.tf`: the per-tick message
  types, the tick row, the channel table and the link transforms;
- :mod:`.tap`: recording a run as a hook of its tick loop (deploy, eval, ``sim --record``),
  and the robot node's recording (the tap, what it receives and what it sends);
- :mod:`.replay`: ``hoapstack replay`` (controller, sim, republish);
- :mod:`.logs`: reading back (one-line errors for bad files), summaries and gaps, crash
  recovery, arrays, plots.

See ``docs/recording.md``.
"""

"""The deployment's nodes over the wire layer.

- :mod:`.robot` (with :mod:`.robot_wire`, :mod:`.inbox`, :mod:`.scenario`): backend +
  whole-body controller at 1 kHz, the learned task's scenario, commands, watchdog, estop;
- :mod:`.policy`: the learned policy answering the robot's state;
- :mod:`.launch`: run one node here or both as processes; :mod:`.tools`: estop, status.

See ``docs/deploy.md``.
"""

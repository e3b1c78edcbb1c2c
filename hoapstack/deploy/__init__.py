"""Deployment of learned policies on the robot over Zenoh, recorded to MCAP.

The wire and the bus, and the nodes on them:

- :mod:`.keys`: the key scheme, ``hoap/<robot id>/...``, and robot id checks;
- :mod:`.cdr`, :mod:`.schema`, :mod:`.messages`: ROS 2 messages (``ros2msg`` + ``cdr``),
  the same bytes over Zenoh and into MCAP;
- :mod:`.validate`: checks on receipt; every bad payload raises
  :class:`~.errors.PayloadRejected` with a countable code;
- :mod:`.zenoh_config`, :mod:`.bus`: the Zenoh config (loopback defaults, exposure checks)
  and session helpers;
- :mod:`.watchdog`: staleness of the command stream;
- :mod:`.nodes`: the robot node, the policy node, running them, estop and status clients.

See ``docs/deploy.md``.
"""

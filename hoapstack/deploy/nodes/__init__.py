"""The deployment's nodes over the wire layer.

- :mod:`.robot` (with :mod:`.robot_wire`, :mod:`.inbox`, :mod:`.startup`,
  :mod:`.handovers`): backend + whole-body controller at 1 kHz, commands, watchdog,
  estop, the hooks of every tick loop of a run (:meth:`.robot.RobotNode.loop_hooks`);
- the tasks that feed the robot node's tick loop: :mod:`.punch` (the learned task's
  scenario, :mod:`.scenario`), :mod:`.noball` (on the runtime's start-up/stop sequence),
  :mod:`.playback` (a served joint trajectory);
- :mod:`.policy`: the learned policy answering the robot's state;
- :mod:`.launch`: run one node here (``run_task`` picks the task) or both as processes;
  :mod:`.tools`: estop, status.

The modules are layered (an import-linter contract in ``pyproject.toml``): launch, then
the tasks, then the node, its wire and its inbox; nothing below imports upward.
See ``docs/deploy.md``.
"""

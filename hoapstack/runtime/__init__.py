"""What ``sim``, ``train``, ``eval`` and ``deploy`` all run: the fixed-rate loop, fall
detection, scenarios (push, punch) and run logs."""

"""An emulated HOAP-2 on a pseudo-terminal: firmware, plants, the pty runner, a child process.

Run as ``python -m hoapstack.hal.emulator`` (what ``hoapstack emulate`` also runs).
"""

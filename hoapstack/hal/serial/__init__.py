"""The real HOAP-2 over a serial link: the backend, its session checks, its state, RT options.

The bytes on the wire are :mod:`hoapstack.hal.wire`'s, shared with the emulator.
"""

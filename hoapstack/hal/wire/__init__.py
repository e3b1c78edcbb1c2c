"""The HOAP-2 wire: COBS + CRC-32 framing, message layouts, and a counting link.

Shared by both ends of the serial line: the host's backend (:mod:`hoapstack.hal.serial`)
and the emulated robot (:mod:`hoapstack.hal.emulator`). See docs/protocol.md.
"""

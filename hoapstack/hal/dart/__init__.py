"""The DART-simulated HOAP-2: the backend over one Simulation (world, servos, sensors, ball).

Only this subpackage imports dartpy; nothing outside ``hal/dart`` needs it (the
engine-independent sensor maths is :mod:`hoapstack.hal.sensor_models`).
"""

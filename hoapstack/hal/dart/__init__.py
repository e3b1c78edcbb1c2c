"""The DART-simulated HOAP-2: world, URDF loader, servo model, sensors, the ball, plant errors.

Only this subpackage imports dartpy; nothing outside ``hal/dart`` needs it.
"""

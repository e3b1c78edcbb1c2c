"""hoapstack: a HOAP-2 humanoid stack from DART simulation to the real robot.

Implements Matsubara et al. 2008, "Learning to acquire whole-body humanoid
centre of mass movements to achieve dynamic tasks".
"""

from hoapstack.exceptions import CalibrationError, HoapError, ModelError, UnknownName

__version__ = "0.1.0"
__all__ = ["CalibrationError", "HoapError", "ModelError", "UnknownName", "__version__"]

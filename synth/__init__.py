"""natsynth.synth — dimensional kinematic synthesis in natural coordinates.

After Jiménez, Álvarez, Cardenal & Cuadrado, Mech. Mach. Theory 32(3) 323-341, 1997.
"""

from .errors import SpecError
from .kinematics import Analysis, Drive, SweepResult
from .model import Model
from .problem import Problem
from .result import SynthesisResult
from .solve import solve, synthesize
from .spec import load_spec

__all__ = ["Analysis", "Drive", "Model", "Problem", "SpecError", "SweepResult",
           "SynthesisResult", "load_spec", "solve", "synthesize"]
__version__ = "0.1.0"

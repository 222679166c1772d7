"""Least-squares methods, one module each; all return a :class:`synth.solvers.result.SynthesisResult`
through the single front :func:`synth.solvers.front.solve`."""

from .gauss_newton import gauss_newton
from .levenberg_marquardt import levenberg_marquardt
from .trf import trf

METHODS = {"gn": gauss_newton, "lm": levenberg_marquardt, "trf": trf}

__all__ = ["METHODS", "gauss_newton", "levenberg_marquardt", "trf"]

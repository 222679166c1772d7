"""Constraint kinds: one module per kind, registered in :data:`KINDS` by name.

A kind registers by being defined (:class:`ConstraintKind` subclasses that set their own
``name``), so importing every module of this package registers every kind: a new kind is one
new file here, and no list names it.
"""

import importlib
import pkgutil

from .base import KINDS, ConstraintKind, Instance
from .fields import describes_configuration

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

# each kind's class under its own name, as the package's (e.g. ``constraints.Distance``)
globals().update({k.__name__: k for k in KINDS.values()})

__all__ = ["KINDS", "ConstraintKind", "Instance", "describes_configuration"] + [k.__name__ for k in KINDS.values()]

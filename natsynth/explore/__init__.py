"""Design-space exploration on Dask: multi-start atlases (``natsynth explore``), implicit-function
sensitivities (``natsynth sensitivity``) and tolerance Monte Carlo (``natsynth montecarlo``).

The package imports none of its modules: ``natsynth.explore.cli`` registers the sub-commands
(natsynth.cli's table names it), so a module here that imports a sibling never imports itself
back through this file."""

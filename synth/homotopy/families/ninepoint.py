"""Nine-point path generation of a four-bar, pivots and lengths free (Wampler, Morgan and Sommese
1992): the registry's view of :mod:`synth.homotopy.ninepoint` (equations, symmetry group),
:mod:`synth.homotopy.ninepoint_model` (structure, parameters, the map to the model) and
:mod:`synth.homotopy.ninepoint_solve` (the stored orbit representatives, tracking, Dask).

Its start set is stored as orbit representatives (1442 of the 8652 solutions: the group of the
dyad swap and the Roberts cognates commutes with tracking), so this family solves a model itself
(:meth:`NinePoint.solve_model`) rather than through :func:`synth.homotopy.certified.solve_family`,
which tracks every stored solution.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ...core.model import Model
from .. import ninepoint as nine
from .. import ninepoint_model as nm
from . import Family


class NinePoint(Family):
    key = nine.FAMILY
    n, k = nine.NX, nine.NP
    expected = nine.GENERIC_COUNT
    describe = "four-bar path generation, nine precision points, free pivots (WMS 1992: 8 isotropic unknowns)"
    solves_itself: ClassVar[bool] = True

    @property
    def start_file(self) -> str:
        return "ninepoint_generic.npz"

    def matches(self, model: Model) -> bool:
        return nm.matches(model)

    def parameters(self, model: Model) -> np.ndarray:
        return nm.parameters(model)

    def F(self, x: np.ndarray, p: np.ndarray):
        return nine.F(x, p)

    def to_model_x(self, problem, x_family: np.ndarray) -> np.ndarray:
        return nm.to_model_x(problem, nm.precision_points(problem.layout.model), x_family)

    def random_instance(self, rng: np.random.Generator) -> np.ndarray:
        """Nine points on the coupler curve of a random crank-rocker (a real instance with at
        least one real solution)."""
        A, B = (0.0, 0.0), (rng.uniform(3, 5), rng.uniform(-1, 1))
        cp = nine.coupler_points(A, B, 1.0, rng.uniform(3.5, 4.5), rng.uniform(3.0, 3.5),
                                 complex(rng.uniform(-0.5, 1.5), rng.uniform(0.5, 1.5)),
                                 np.sort(rng.uniform(0, 2 * np.pi, 9)))
        return nine.params_of(np.c_[cp["P"].real, cp["P"].imag])

    def solve_model(self, model: Model, *, gamma_seed: int = 0, classify: bool = True, workers: int | None = None,
                    log=None):
        """The model's HomotopyReport from the stored orbit representatives: tracked (on a local
        Dask cluster of ``workers`` processes when ``workers`` ≥ 2), orbits added, polished,
        mapped to the model, real ones classified (:func:`ninepoint_model.model_report`)."""
        import time

        from .. import ninepoint_solve as ns

        t0 = time.perf_counter()
        p = self.parameters(model)
        g = ns.Generic.load()
        log and log(f"  family {self.key}: {len(g.x)} stored orbit representatives "
                    f"({g.count} solutions); tracking {len(g.x)} paths")
        if workers is not None and workers >= 2:
            from dask.distributed import Client, LocalCluster

            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cl, Client(cl) as client:
                inst = ns.solve(p, g, client, seed=gamma_seed)
                lines, verdict = self._account(inst, classify, log)
                rep = nm.model_report(model, inst, classify=classify, seed=gamma_seed, client=client)
        else:
            inst = ns.solve(p, g, seed=gamma_seed)
            lines, verdict = self._account(inst, classify, log)
            rep = nm.model_report(model, inst, classify=classify, seed=gamma_seed)
        rep.method = f"family {self.key}"
        rep.seconds = time.perf_counter() - t0
        rep.complete, rep.certificate = inst.complete, verdict
        rep.atlas_panels = 12      # natsynth homotopy / explore draw atlas.png of the first 12 real
        return rep

    @staticmethod
    def _account(inst, classify: bool, log):
        """How every stored path ended and the verdict, said before the (slow) classification."""
        from .. import ninepoint_solve as ns

        lines, verdict = ns.account(inst)
        for line in [*lines, "  " + verdict]:
            log and log(line)
        if classify and log:
            log(f"  classifying the {int(inst.real.sum())} real solutions (two circuit traces each: seconds a design)")
        return lines, verdict

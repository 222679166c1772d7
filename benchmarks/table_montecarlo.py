"""Monte Carlo on a hardpoint table (issue 25 item 3): ±0.5 mm uniform on every coordinate of
every point of examples/suspensions/double_wishbone.toml, 10,000 brute-force samples (each the
moved table rebuilt and swept: ``natsynth montecarlo`` on Dask), without and with re-alignment at
design; σ of camber and toe at full rebound and full bump against the linear propagation of the
table sensitivities (the fast path). The brute force is the reference.

    python -m benchmarks.table_montecarlo [--samples 10000] [--workers 2] [--json benchmarks/table_montecarlo.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TABLE = ROOT / "examples" / "suspensions" / "double_wishbone.toml"
TRAVEL = [-100.0, 100.0]
MODES = (None, "toe", "toe+camber")


def run(samples: int, workers: int) -> dict:
    from natsynth.explore.table_mc import run_table_montecarlo

    rec: dict = {"table": str(TABLE.relative_to(ROOT)), "tolerance": "all=0.5 mm, uniform", "samples": samples,
                 "workers": workers, "travel_mm": TRAVEL, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                 "load_average": os.getloadavg()[0], "modes": {}}
    for mode in MODES:
        t0 = time.perf_counter()
        r = run_table_montecarlo(str(TABLE), None, ["all=0.5"], None, "uniform", samples, 0, workers, None,
                                 TRAVEL, 5, mode, log=lambda *a: None)
        wall = time.perf_counter() - t0
        m: dict = {"wall_s": round(wall, 1), "failed": r["failed"]}
        for q in ("camber_deg", "toe_deg"):
            b = r["bands"][q]
            for end, k in (("rebound", 0), ("bump", -1)):
                mc, lin = float(b["mc_std"][k]), float(b["lin_std"][k])
                m[f"{q}_{end}"] = {"mc_std": mc, "lin_std": lin, "rel_diff": abs(lin - mc) / mc}
        rec["modes"][mode or "none"] = m
        print(mode or "none", json.dumps(m), flush=True)
    return rec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", help="write the record here (benchmarks/table_montecarlo.json)")
    a = ap.parse_args()
    rec = run(a.samples, a.workers)
    if a.json:
        Path(a.json).write_text(json.dumps(rec, indent=2) + "\n")


if __name__ == "__main__":
    main()

"""Which real homotopy solutions of Example 1 a multi-start atlas finds, and which it misses.

    python -m benchmarks.homotopy_atlas ATLAS_DIR [ATLAS_DIR ...] [--homotopy benchmarks/homotopy_example1.json]

ATLAS_DIR is the ``--out`` of ``natsynth explore examples/fourbar_path.toml --starts N ...``
(its ``solutions.csv`` and ``summary.json``); the homotopy set is the certified one written by
``benchmarks.homotopy_certify``. Two designs are the same when every design variable agrees to
1e-6 relative to the largest. The 20,000-start atlas takes about an hour on this 2-core machine
(5.9 starts/s on 2 Dask workers at load 2-6; its output is kept in
``benchmarks/homotopy_atlas20000ind/``), so it is a command to run, not a test:

    python -m natsynth.cli explore examples/fourbar_path.toml --starts 20000 --poses independent \\
        --prove 0 --out /tmp/atlas20000 && python -m benchmarks.homotopy_atlas /tmp/atlas20000
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAMES = ["L1A", "L12", "L2B", "L13", "L23", "W"]


def same(a: dict[str, float], b: dict[str, float], tol: float = 1e-6) -> bool:
    scale = max(1.0, *(abs(b[n]) for n in NAMES))
    return all(abs(abs(a[n]) - abs(b[n])) <= tol * scale for n in NAMES)


def compare(atlas_dir: Path, real: list[dict]) -> dict:
    rows = list(csv.DictReader((atlas_dir / "solutions.csv").open()))
    summary = json.loads((atlas_dir / "summary.json").read_text())
    atlas = [{n: float(r[n]) for n in NAMES} for r in rows]
    found, missed = [], []
    for k, s in enumerate(real):
        hits = [i for i, a in enumerate(atlas) if same(a, s["design"])]
        (found if hits else missed).append({"homotopy": k, "atlas_id": [rows[i]["id"] for i in hits],
                                            "max_link": max(abs(s["design"][n]) for n in NAMES[:5])})
    extra = [rows[i]["id"] for i, a in enumerate(atlas) if not any(same(a, s["design"]) for s in real)]
    return {"atlas": str(atlas_dir), "starts": summary.get("starts"), "seed": summary.get("seed"),
            "poses": summary.get("poses"), "atlas_distinct": len(rows), "found": found, "missed": missed,
            "atlas_not_in_homotopy": extra}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks.homotopy_atlas")
    ap.add_argument("atlas", nargs="+")
    ap.add_argument("--homotopy", default=str(ROOT / "benchmarks/homotopy_example1.json"))
    a = ap.parse_args(argv)
    real = json.loads(Path(a.homotopy).read_text())["real"]
    for d in a.atlas:
        r = compare(Path(d), real)
        print(f"{d}: {r['starts']} starts (seed {r['seed']}, poses {r['poses']}): {r['atlas_distinct']} distinct; "
              f"finds {len(r['found'])} of {len(real)} real homotopy solutions "
              f"{[f['homotopy'] for f in r['found']]}, misses {[m['homotopy'] for m in r['missed']]} "
              f"(longest link of the missed: {sorted(round(m['max_link'], 1) for m in r['missed'])}); "
              f"atlas designs not in the homotopy set: {r['atlas_not_in_homotopy']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

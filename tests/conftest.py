"""Test-wide settings. The machines are shared and noisy (2 cores): hypothesis judges its examples,
not their wall time, so its per-example deadline is off everywhere."""

import os

from hypothesis import settings

# a test that solves under NATSYNTH_KERNEL=auto with numba installed and its cache cold would
# start the detached kernel build (a minute of both cores) beside the suite, it and every
# subprocess it starts; the tests of that build clear this themselves
os.environ["NATSYNTH_BACKGROUND_BUILD"] = "0"

settings.register_profile("natsynth", deadline=None)
settings.load_profile("natsynth")


def read_csv_with_defaults(path, numeric=True):
    """Read a CSV natsynth wrote as a user would: ``pandas.read_csv(path)`` and
    ``numpy.genfromtxt(path, delimiter=",", names=True)``, no options; both give the rows and
    columns its sidecar ``path.json`` states, and with ``numeric`` every pandas column is numeric.
    The sidecar's provenance names this natsynth. Returns the pandas frame."""
    import json

    import numpy as np
    import pandas as pd  # a declared test dependency: missing, the test fails (no skip)

    import natsynth
    with open(f"{path}.json", encoding="utf-8") as f:
        side = json.load(f)
    df = pd.read_csv(path)
    assert df.shape == (side["rows"], len(side["columns"])), (str(path), df.shape)
    assert list(df.columns) == side["columns"]
    if numeric:
        assert all(pd.api.types.is_numeric_dtype(t) for t in df.dtypes), (str(path), df.dtypes.to_dict())
    if side["rows"]:  # (genfromtxt warns on a header-only file)
        a = np.atleast_1d(np.genfromtxt(path, delimiter=",", names=True))
        assert a.shape == (side["rows"],) and len(a.dtype.names) == len(side["columns"]), str(path)
    assert side["provenance"] is None or side["provenance"]["natsynth"] == natsynth.__version__
    return df

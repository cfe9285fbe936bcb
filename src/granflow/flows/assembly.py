"""Pieces of a ``results.nc`` Dataset that several flows assemble alike.

* :func:`add_scalars`: a table ``{name: (value, units, long_name)}`` as 0-d variables;
* :func:`merge_measurements`: the measurements of sections 4 and 6 (the velocity
  distributions, P(theta), g(theta), the pair correlations) merged in, those that hold data.
"""

from __future__ import annotations

import xarray as xr

__all__ = ["add_scalars", "merge_measurements"]


def add_scalars(ds: xr.Dataset, scalars) -> xr.Dataset:
    """``ds`` with the scalars ``{name: (value, units, long_name)}`` added as 0-d variables."""
    for name, (value, units, long_name) in scalars.items():
        ds[name] = ((), value, {"units": units, "long_name": long_name})
    return ds


def merge_measurements(ds, velocity=None, angles=None, contacts=None, pairs=None) -> xr.Dataset:
    """``ds`` merged with the measurements of sections 4 and 6 that are given and hold data:
    the velocity distributions, P(theta) (its counts as ``P_counts``), g(theta) (as
    ``g_counts``; only beside P(theta)) and the pair correlations (``pair_n``,
    ``pair_n_test``). ``angles`` must already hold the counts (``reset().accumulate(...)``)."""
    parts = [ds]
    if velocity is not None:
        parts.append(velocity.to_dataset().drop_attrs(deep=False))
    if angles is not None and angles.counts.sum() > 0:
        parts.append(angles.to_dataset().rename(counts="P_counts").drop_attrs(deep=False))
        if contacts is not None and contacts.counts.sum() > 0:
            con = contacts.to_dataset().rename(counts="g_counts")
            parts.append(con.drop_attrs(deep=False))
    if pairs is not None and pairs.n_samples > 0:
        pairs_ds = pairs.to_dataset().rename(n="pair_n", n_test="pair_n_test")
        parts.append(pairs_ds.drop_attrs(deep=False))
    return xr.merge(parts, compat="override")

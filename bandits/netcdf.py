"""Atomic netCDF writes, shared by scenes, instances and results."""

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import xarray as xr


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; it is renamed onto ``path`` when the block ends without error.

    A reader never sees a half-written file, and an interrupted write leaves the
    previous file (if any) in place and no temporary file behind.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_netcdf(ds: xr.Dataset | xr.DataTree, path, encoding: dict | None = None) -> Path:
    """Write ``ds`` (a Dataset, or a DataTree as netCDF groups) atomically (:func:`atomic_path`) with the netCDF4 engine."""
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", encoding=encoding)
    return Path(path)

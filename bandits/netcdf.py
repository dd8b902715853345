"""Atomic netCDF writes, shared by scenes, instances, results and agents (:mod:`bandits.files`)."""

from pathlib import Path

import xarray as xr

from bandits.files import atomic_path, check_input_path

__all__ = ["atomic_path", "write_netcdf"]


def write_netcdf(ds: xr.Dataset | xr.DataTree, path, encoding: dict | None = None) -> Path:
    """Write ``ds`` (a Dataset, or a DataTree as netCDF groups) atomically (:func:`bandits.files.atomic_path`) with the netCDF4 engine."""
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="netcdf4", encoding=encoding)
    return Path(path)


def open_netcdf(path, what: str, *, hint: str | None = None, load: bool = True) -> xr.Dataset:
    """Open the netCDF file ``path`` (a ``what``, e.g. "results file"), loaded into memory unless ``load=False``.

    Raises
    ------
    ValueError
        One line naming the file for a missing path, a folder, or a file that
        is not readable netCDF (empty, truncated, another format), with
        ``hint`` appended when given.
    """
    path = check_input_path(path, what=what)
    try:
        ds = xr.open_dataset(path, engine="netcdf4")
        if load:
            with ds:
                ds = ds.load()
    except (OSError, ValueError, RuntimeError, KeyError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        size = path.stat().st_size
        raise ValueError(f"{path} is not a readable {what} ({size} bytes; {reason})" + (f"; {hint}" if hint else "")) from None
    return ds


#: The attribute that records which format a file of the project follows, as ``"<kind>/<version>"``.
FORMAT_ATTR = "aif_cmab_format"
#: The format version this code writes and reads, per kind of file. A file without the attribute was
#: written before formats were versioned, and is version 1.
FORMAT_VERSIONS = {"results": 1, "instance": 1, "scene": 1, "analysis": 1, "agent": 4, "log": 1}  # a sweep cell is a results file


def format_stamp(kind: str) -> dict:
    """The attribute to write on a file of ``kind`` (:data:`FORMAT_VERSIONS`)."""
    return {FORMAT_ATTR: f"{kind}/{FORMAT_VERSIONS[kind]}"}


def check_format(attrs: dict, kind: str, path) -> None:
    """Refuse a file of ``kind`` whose format version is not the one this code reads.

    Raises
    ------
    ValueError
        Naming the file, the version it has and the version this aif-cmab reads.
    """
    stamp = str(attrs.get(FORMAT_ATTR, f"{kind}/1"))
    found_kind, _, version = stamp.partition("/")
    expected = FORMAT_VERSIONS[kind]
    if found_kind != kind:
        raise ValueError(f"{path} is marked as a {found_kind} file ({stamp}), not {kind}")
    if not version.isdigit() or int(version) != expected:
        age = "an older" if version.isdigit() and int(version) < expected else "another"
        raise ValueError(f"{path} is {kind} format {version}, written by {age} aif-cmab; this aif-cmab reads {kind} format {expected}")

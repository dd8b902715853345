"""``aif-cmab combine``: a sweep folder into one netCDF."""


def add_parser(sub) -> None:
    """Add the ``combine`` command to the subparsers ``sub``."""
    comb = sub.add_parser("combine", help="combine a sweep folder into one netCDF (a group per grid block)")
    comb.add_argument("folder", help="a folder written by 'aif-cmab sweep'")
    comb.add_argument("--out", default=None, help="netCDF to write (default: FOLDER/combined.nc)")
    comb.set_defaults(func=handle)


def handle(args) -> int:
    from pathlib import Path

    from bandits.files import check_output_path
    from bandits.netcdf import write_netcdf
    from evaluation.sweep import combine

    out = check_output_path(Path(args.out) if args.out else Path(args.folder) / "combined.nc", what="--out")
    tree = combine(args.folder)
    write_netcdf(tree, out)
    for node in tree.children.values():
        print(f"{node.name}: " + ", ".join(f"{d} {n}" for d, n in node.dataset.sizes.items()))
    if tree.attrs.get("skipped_files"):
        print(f"skipped (not cells of this sweep): {tree.attrs['skipped_files']}")
    print(f"wrote {out}")
    return 0

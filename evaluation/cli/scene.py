"""``aif-cmab scene``: make, load or plot a hyperspectral scene."""

import time


def add_parser(sub) -> None:
    """Add the ``scene`` command to the subparsers ``sub``."""
    scene = sub.add_parser("scene", help="make, load or plot a hyperspectral scene (netCDF)")
    scene_sub = scene.add_subparsers(dest="scene_command", metavar="SCENE_COMMAND", required=True)
    synth = scene_sub.add_parser(
        "synth",
        help="write the seeded synthetic Cuprite-like scene",
        description="Two hydrothermal centres with concentric alteration zones, 2-4 of the 14 USGS endmembers per "
        "pixel, brightness variation, noise at the stated SNR, a fine label map of mixture labels, and ragged "
        "invalid borders (spectra and labels missing on different pixels). Written block by block.",
    )
    synth.add_argument("--out", required=True, help="scene netCDF to write")
    synth.add_argument("--seed", type=int, default=0, help="seed (default: 0)")
    synth.add_argument(
        "--shape",
        type=int,
        nargs=2,
        metavar=("HEIGHT", "WIDTH"),
        default=None,
        help="size in pixels (default: 1100 1100, room for 10 sites of 250 x 200)",
    )
    synth.add_argument("--paper-size", action="store_true", help="the paper's 2673 x 2389 pixels")
    synth.add_argument(
        "--snr", type=float, default=200.0, help="signal-to-noise ratio against each band's mean endmember reflectance (default: 200)"
    )
    synth.add_argument("--quiet", action="store_true", help="no progress bar")
    envi = scene_sub.add_parser(
        "load-envi",
        help="turn an ENVI cube and a label map into a scene",
        description="Memory-maps the cube (SPy), keeps the 97 bands of the project's grid (nearest good band within "
        "its FWHM), applies the header's reflectance scale factor and data ignore value, and writes the scene "
        "block by block.",
    )
    envi.add_argument("cube", help="the cube's ENVI header (.hdr)")
    envi.add_argument("--labels", required=True, help="label map: ENVI classification (.hdr) or GeoTIFF (.tif, needs rasterio)")
    envi.add_argument("--label-names", default=None, help="text file with one label name per line (values 0..n-1)")
    envi.add_argument("--image", default=None, help="the cube's image file when SPy cannot find it next to the header")
    envi.add_argument("--nodata", type=float, default=None, help="no-data value (default: the header's data ignore value)")
    envi.add_argument("--out", required=True, help="scene netCDF to write")
    envi.add_argument("--quiet", action="store_true", help="no progress bar")
    splot = scene_sub.add_parser("plot", help="false colour with sites, class map, spectra per class (PNG)")
    splot.add_argument("scene", help="a scene netCDF")
    splot.add_argument("--instance", default=None, help="an instance file whose sites to outline")
    splot.add_argument("--cluster-map", default=None, help="fine_label,class CSV (default: the packaged one)")
    splot.add_argument("--out", required=True, help="folder for the PNGs")
    scene.set_defaults(func=handle)


def handle(args) -> int:
    from bandits.files import check_output_path
    from bandits.scene import open_scene, scene_from_envi, write_synthetic_scene
    from bandits.scene.synthetic import DEFAULT_SHAPE, PAPER_SHAPE
    from inference.validation import check_seed

    check_output_path(args.out, what="--out", folder=args.scene_command == "plot")
    if args.scene_command == "synth":
        check_seed(args.seed, "--seed")
    t0 = time.perf_counter()
    if args.scene_command == "synth":
        shape = PAPER_SHAPE if args.paper_size else tuple(args.shape or DEFAULT_SHAPE)
        if not 0 < args.snr < float("inf"):
            raise ValueError(f"--snr must be positive and finite, got {args.snr}")
        path = write_synthetic_scene(args.out, args.seed, shape, snr=args.snr, progress=not args.quiet)
    elif args.scene_command == "load-envi":
        names = None
        if args.label_names:
            with open(args.label_names) as fh:
                names = [line.strip() for line in fh if line.strip()]
        path = scene_from_envi(
            args.cube, args.labels, args.out, image_path=args.image, label_names=names, nodata=args.nodata, progress=not args.quiet
        )
    else:
        from bandits.scene import open_instance_dataset, read_cluster_map
        from evaluation.scene_plots import scene_figures

        scene = open_scene(args.scene)
        inst = open_instance_dataset(args.instance) if args.instance else None
        cmap = read_cluster_map(args.cluster_map) if args.cluster_map else None
        for p in scene_figures(scene, args.out, inst, cmap):
            print(f"wrote {p}")
        return 0
    scene = open_scene(path)
    valid = scene["valid"].values & (scene["label"].values >= 0)
    print(
        f"wrote {path}: {scene.sizes['y']} x {scene.sizes['x']} pixels x {scene.sizes['band']} bands, "
        f"{valid.mean():.1%} valid, {len(set(scene['label'].values[valid].ravel().tolist()))} fine labels "
        f"({time.perf_counter() - t0:.1f} s)"
    )
    return 0

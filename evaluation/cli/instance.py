"""``aif-cmab instance``: build a bandit instance from a scene, or plot one."""

import time


def add_parser(sub) -> None:
    """Add the ``instance`` command to the subparsers ``sub``."""
    inst = sub.add_parser("instance", help="build a bandit instance from a scene, or plot one")
    inst_sub = inst.add_subparsers(dest="instance_command", metavar="INSTANCE_COMMAND", required=True)
    build = inst_sub.add_parser(
        "build",
        help="scene -> PCA -> classes -> sites -> Theta* by softmax regression -> instance netCDF",
        description="Invalid mask (missing spectra or labels), 97 bands, PCA fitted on all valid pixels, fine "
        "labels clustered to 14 classes, K non-overlapping sites (given, or chosen among windows with >= 90%% valid "
        "pixels: by default one site per mission target first, the window holding most of it, then greedily by "
        "class entropy), Theta*_k by softmax regression (optax Adam, 80/20 split).",
    )
    build.add_argument("scene", help="a scene netCDF")
    build.add_argument("--sites", type=int, default=None, help="number of sites K to choose (default: 10, or the number of --windows)")
    build.add_argument("--windows", default=None, help="top-left corners 'y0,x0;y0,x0;...' instead of choosing")
    build.add_argument(
        "--targets",
        default=None,
        help="comma-separated mission targets, each reserved the window that holds most of it "
        "(default: the packaged scenarios' targets, pyrophyllite,kaolinite,mica,smectite)",
    )
    build.add_argument(
        "--rule",
        choices=("targets", "entropy"),
        default="targets",
        help="site rule: mission targets first, then label entropy (default), or entropy only",
    )
    build.add_argument(
        "--site-size", type=int, nargs=2, metavar=("HEIGHT", "WIDTH"), default=(250, 200), help="site window in pixels (default: 250 200)"
    )
    build.add_argument("--components", type=int, default=8, help="PCA components C (default: 8)")
    build.add_argument("--cluster-map", default=None, help="fine_label,class CSV (default: the packaged one)")
    build.add_argument("--seed", type=int, default=0, help="seed of the split and of Adam's minibatches (default: 0)")
    build.add_argument("--out", required=True, help="instance netCDF to write")
    build.add_argument("--quiet", action="store_true", help="no progress bar")
    iplot = inst_sub.add_parser("plot", help="explained variance, confusion matrices, bias histograms (PNG)")
    iplot.add_argument("instance", help="an instance netCDF, or cuprite for the default (cached) instance")
    iplot.add_argument("--out", required=True, help="folder for the PNGs")
    inst.set_defaults(func=handle)


def handle(args) -> int:
    from bandits.files import check_output_path
    from evaluation.cli.catalog import check_instance_spec

    check_output_path(args.out, what="--out", folder=args.instance_command == "plot")
    if args.instance_command == "plot":
        check_instance_spec(args.instance)  # before JAX loads
    from bandits.scene import build_instance, open_instance_dataset, open_scene, parse_sites, read_cluster_map, write_instance
    from evaluation.scene_plots import instance_figures

    if args.instance_command == "plot":
        from bandits.scene.default import instance_path

        for p in instance_figures(open_instance_dataset(instance_path(args.instance, progress=True)), args.out):
            print(f"wrote {p}")
        return 0
    from inference.validation import check_seed

    check_seed(args.seed, "--seed")
    windows = parse_sites(args.windows, tuple(args.site_size)) if args.windows else None
    if args.sites is not None and args.sites <= 0:
        raise ValueError(f"--sites must be positive, got {args.sites}")
    if windows and args.sites is not None and args.sites != len(windows):
        raise ValueError(f"--windows gives {len(windows)} sites and --sites asks for {args.sites}; give one of them")
    args.sites = len(windows) if windows else (args.sites or 10)
    from bandits.instance import MINERAL_CLASSES
    from bandits.scene.sites import target_classes
    from evaluation.scenarios import packaged_targets

    targets = packaged_targets() if args.targets is None else tuple(t.strip() for t in args.targets.split(",") if t.strip())
    target_classes(targets, MINERAL_CLASSES)  # before the scene is read
    if args.rule == "targets" and len(targets) > args.sites and not args.windows:
        raise ValueError(f"{len(targets)} targets ({', '.join(targets)}) for --sites {args.sites}: each target needs a site of its own")
    t0 = time.perf_counter()
    scene = open_scene(args.scene)
    sites = windows
    ds = build_instance(
        scene,
        n_sites=args.sites,
        sites=sites,
        site_size=tuple(args.site_size),
        n_components=args.components,
        cluster_map=read_cluster_map(args.cluster_map) if args.cluster_map else None,
        seed=args.seed,
        progress=not args.quiet,
        targets=targets,
        site_rule=args.rule,
        precision=args.precision,
    )
    path = write_instance(ds, args.out)
    acc = ds["test_accuracy"].values
    evr = float(ds["explained_variance_ratio"].values[: args.components].sum())
    print(
        f"wrote {path} ({time.perf_counter() - t0:.1f} s): {ds.sizes['arm']} sites, {ds.sizes['pixel']} pixels max, "
        f"explained variance at {args.components} components {evr:.4f}"
    )
    print(f"test accuracy per site: mean {acc.mean():.1%}, min {acc.min():.1%}, max {acc.max():.1%}")
    return 0

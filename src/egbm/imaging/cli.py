"""``egbm segment PHOTO ...``: photograph to mineral map and grain fabric."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser(
        "segment", help="segment a specimen photo into minerals and vectorise its grain fabric",
        description="Segment an sRGB photo in CIE L*a*b* (paper section 2), enhance it (median "
                    "filter, speck removal) and write the mineral raster, grain raster, grain "
                    "polygons, boundary segments, statistics and figures into --out.")
    p.add_argument("photo", help="8-bit sRGB photo (PNG, JPEG, TIFF)")
    p.add_argument("--pixel-size-mm", type=float, required=True, help="pixel side in mm (> 0)")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--thresholds", metavar="L1,L2,B",
                      help="L* biotite|quartz, L* quartz|feldspar, b* plagioclase|K-feldspar (Table 1)")
    mode.add_argument("--auto", action="store_true", help="use automatic thresholds (Gaussian mixture)")
    p.add_argument("--median-radius-px", type=int, default=5,
                   help="median filter radius r, kernel 2r+1, on L* and b* (default 5; 0 = off)")
    p.add_argument("--min-speck-px", type=int, default=400,
                   help="regions smaller than this many pixels go to their dominant neighbour (default 400)")
    p.add_argument("--simplify-px", type=float, default=1.5,
                   help="boundary simplification tolerance in px (default 1.5; 0 = exact pixel edges)")
    p.add_argument("--split-delta-e", type=float, default=None,
                   help="also split one mineral into grains where its colour jumps by this Delta E "
                        "(default: off; a grain is a connected region of one mineral)")
    p.add_argument("--no-figures", action="store_true", help="skip Figures 2, 3, 5, A2")
    p.add_argument("--out", required=True, help="output folder")
    p.set_defaults(func=_run)
    register_pool(sub)


def _run(args) -> int:
    from egbm.imaging.pipeline import segment_photo
    from egbm.imaging.segment import Thresholds

    if args.pixel_size_mm is None or not args.pixel_size_mm > 0:
        raise ValueError(f"--pixel-size-mm: {args.pixel_size_mm}; expected a positive number (mm)")
    thresholds = Thresholds.parse(args.thresholds) if args.thresholds else None
    summary = segment_photo(photo=args.photo, out_dir=args.out, pixel_size_m=args.pixel_size_mm * 1e-3,
                            thresholds=thresholds, auto=args.auto, median_radius_px=args.median_radius_px,
                            min_speck_px=args.min_speck_px, simplify_px=args.simplify_px,
                            split_delta_e=args.split_delta_e,
                            figures=not args.no_figures)
    comp = ", ".join(f"{k} {100 * v:.2f} %" for k, v in summary["composition"].items())
    print(f"{args.photo}: {summary['grain_counts']['all']} grains; {comp}; outputs in {args.out}")
    return 0


def register_pool(sub) -> None:
    p = sub.add_parser("grain-sizes", help="per-mineral grain-size fits pooled over photographs (VGBM input)")
    p.add_argument("tables", nargs="+", help="grains.csv files written by egbm segment")
    p.add_argument("--out", required=True, help="JSON to write")
    p.set_defaults(func=_pool)


def _pool(args) -> int:
    from egbm.imaging.pool import pool_grain_sizes

    data = pool_grain_sizes(grain_tables=args.tables, out=args.out)
    counts = ", ".join(f"{k} {v['n_grains']}" for k, v in data["minerals"].items())
    print(f"{args.out}: grains pooled from {len(args.tables)} photos ({counts})")
    return 0

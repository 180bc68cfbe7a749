"""``egbm synth``: generate the stand-in photos, thin sections and their figure."""

from __future__ import annotations

import logging
import time

logger = logging.getLogger(__name__)


def _floats(text: str, n: int, what: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"--{what}: expected {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n:
        raise ValueError(f"--{what}: expected {n} comma-separated numbers, got {text!r}")
    return vals


def register(sub) -> None:
    p = sub.add_parser("synth", help="generate stand-in inputs (photos, thin sections) with truth")
    ssub = p.add_subparsers(dest="synth_command", metavar="WHAT", required=True)

    ph = ssub.add_parser("photo", help="one stand-in granite photo (PNG) with its truth beside it")
    ph.add_argument("--specimen", type=int, required=True, help="Table 1 specimen, 1-4")
    ph.add_argument("--seed", type=int, required=True)
    ph.add_argument("--out", required=True, help="photo PNG; X.truth.npz, X.labels.png, X.json "
                    "are written beside it")
    ph.add_argument("--size-px", type=int, default=2400, help="edge length in pixels")
    ph.add_argument("--pixel-size-mm", type=float, default=0.05, help="pixel size in mm")
    ph.add_argument("--composition", default=None,
                    help="area fractions quartz,kfeldspar,plagioclase,biotite (sum 1)")
    ph.add_argument("--thresholds", default=None,
                    help="L1,L2,B in CIE L*a*b* (default: Table 1 of the specimen)")
    ph.set_defaults(func=_photo)

    ts = ssub.add_parser("thinsections", help="two stand-in thin sections with 1,110 microcracks")
    ts.add_argument("--seed", type=int, required=True)
    ts.add_argument("--out-dir", required=True)
    ts.set_defaults(func=_thinsections)

    gm = ssub.add_parser("grainmap", help="one stand-in thin-section grain map (label PNG + CSV, GeoJSON, truth)")
    gm.add_argument("--seed", type=int, required=True)
    gm.add_argument("--name", required=True, help="file stem, e.g. VGBM-1")
    gm.add_argument("--out-dir", required=True)
    gm.add_argument("--composition", required=True,
                    help="percent quartz,kfeldspar,plagioclase,biotite (a Table A2 row)")
    gm.add_argument("--pixel-size-mm", type=float, default=0.05)
    gm.add_argument("--size-mm", type=float, nargs=2, default=(45.0, 25.0), metavar=("W", "H"),
                    help="section size (mm)")
    gm.set_defaults(func=_grainmap)

    fg = ssub.add_parser("figure", help="the photos beside their truth maps")
    fg.add_argument("--photos", nargs="+", required=True, help="photo PNGs written by synth photo")
    fg.add_argument("--out", required=True, help="figure file (.png, .svg, .pdf)")
    fg.add_argument("--crop-px", type=int, default=None, help="show a full-resolution corner")
    fg.set_defaults(func=_figure)


def _photo(args) -> int:
    from egbm.synth.photo import generate_photo

    comp = None
    if args.composition:
        q, k, pl, b = _floats(args.composition, 4, "composition")
        comp = {"quartz": q, "kfeldspar": k, "plagioclase": pl, "biotite": b}
    thr = tuple(_floats(args.thresholds, 3, "thresholds")) if args.thresholds else None
    if args.pixel_size_mm <= 0:
        raise ValueError(f"--pixel-size-mm must be positive, got {args.pixel_size_mm}")
    t0 = time.perf_counter()
    paths = generate_photo(out=args.out, specimen=args.specimen, seed=args.seed,
                           size_px=args.size_px, pixel_size_m=args.pixel_size_mm * 1e-3,
                           composition=comp, thresholds=thr)
    logger.info("wrote %s (+ truth) in %.1f s", paths["photo"], time.perf_counter() - t0)
    return 0


def _thinsections(args) -> int:
    from egbm.synth.thinsection import generate_thinsections

    t0 = time.perf_counter()
    files = generate_thinsections(out_dir=args.out_dir, seed=args.seed)
    logger.info("wrote %d files under %s in %.1f s", len(files), args.out_dir,
                time.perf_counter() - t0)
    return 0


def _grainmap(args) -> int:
    from egbm.synth.grainmap import generate_grain_map

    q, k, pl, b = _floats(args.composition, 4, "composition")
    if args.pixel_size_mm <= 0:
        raise ValueError(f"--pixel-size-mm must be positive, got {args.pixel_size_mm}")
    t0 = time.perf_counter()
    paths = generate_grain_map(out_dir=args.out_dir, name=args.name, seed=args.seed,
                               composition_pct={"quartz": q, "kfeldspar": k, "plagioclase": pl, "biotite": b},
                               pixel_size_mm=args.pixel_size_mm, width_mm=args.size_mm[0],
                               height_mm=args.size_mm[1])
    logger.info("wrote %s (+ CSV, GeoJSON, truth) in %.1f s", paths["png"], time.perf_counter() - t0)
    return 0


def _figure(args) -> int:
    from egbm.synth.figure import save_photo_figure

    out = save_photo_figure(photos=args.photos, out=args.out, crop_px=args.crop_px)
    logger.info("wrote %s", out)
    return 0

"""``egbm stats``: microcrack statistics of thin-section traces (paper section 3)."""

from __future__ import annotations

import logging
from dataclasses import replace

from egbm.config import load_config
from egbm.settings import ThinsectionSettings, bootstrap_seed

logger = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "stats", help="microcrack counts, P21 and length/orientation fits (paper section 3)",
        description="Read microcrack traces and mineral areas; write stats.json, table2.csv, "
                    "traces.csv, Figure 7 and rose diagrams per mineral into --out.")
    p.add_argument("--traces", required=True, metavar="FILE",
                   help="traces: CSV (section,mineral,x1,y1,x2,y2), FracPaQ node file, GeoJSON "
                        "LineStrings or a polyline shapefile")
    p.add_argument("--format", choices=["csv", "fracpaq", "geojson", "shapefile"], default=None,
                   help="traces format (default: from the suffix; .txt etc. = fracpaq)")
    p.add_argument("--config", help="study config: its thinsection section and seeds.bootstrap "
                                    "(flags override)")
    p.add_argument("--unit", choices=["mm", "m", "um", "px"], default=None,
                   help="unit of trace (and polygon) coordinates (default mm; px needs "
                        "--pixel-size-mm)")
    p.add_argument("--areas", metavar="FILE", default=None,
                   help="mineral areas: CSV (section,mineral,area_mm2|area_m2|area_um2|area) or "
                        "GeoJSON polygons (a section boundary; traces are clipped to it)")
    p.add_argument("--areas-raster", metavar="PNG", default=None,
                   help="mineral-code label raster (0 outside, 1-4 minerals); area = pixels x "
                        "pixel area (equation 1)")
    p.add_argument("--pixel-size-mm", type=float, default=None,
                   help="pixel side [mm] of --areas-raster (and of traces with --unit px)")
    p.add_argument("--mineral", default=None,
                   help="mineral for traces/polygons that carry none (e.g. FracPaQ files)")
    p.add_argument("--mineral-map", default=None, metavar="LABEL=MINERAL,...",
                   help="rename trace labels to minerals, e.g. 'intra-q=quartz,intra-p="
                        "plagioclase'")
    p.add_argument("--section", default=None, help="section name where the input has none")
    p.add_argument("--polyline", choices=["trace", "segments"], default="trace",
                   help="a polyline is one trace with its polyline length (default) or one "
                        "trace per segment")
    p.add_argument("--skip-bad-lines", action="store_true",
                   help="skip unusable lines/features (corrupt, zero length, outside, unknown "
                        "mineral) and report how many, instead of stopping with the list")
    defaults = ThinsectionSettings()
    p.add_argument("--bootstrap", type=int,
                   help=f"bootstrap resamples (default {defaults.bootstrap_samples})")
    p.add_argument("--seed", type=int, help="bootstrap seed (default seeds.bootstrap, or 0)")
    p.add_argument("--min-fit-count", type=int,
                   help="fewest traces of a mineral for its distribution fits "
                        f"(default {defaults.min_fit_count})")
    p.add_argument("--no-figures", action="store_true", help="skip Figure 7 and rose diagrams")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=run)


def run(args) -> int:
    from egbm.thinsection.stats import microcrack_statistics

    mineral_map = None
    if args.mineral_map:
        try:
            mineral_map = dict(item.split("=", 1) for item in args.mineral_map.split(",") if item)
        except ValueError as exc:
            raise ValueError(f"--mineral-map {args.mineral_map!r}: expected LABEL=MINERAL pairs "
                             "separated by commas") from exc
    pixel_size = None if args.pixel_size_mm is None else args.pixel_size_mm * 1e-3
    cfg = load_config(args.config) if args.config else {}
    flags = {"traces_format": args.format, "traces_unit": args.unit,
             "bootstrap_samples": args.bootstrap, "min_fit_count": args.min_fit_count}
    settings = replace(ThinsectionSettings.from_config(cfg),
                       **{k: v for k, v in flags.items() if v is not None})
    seed = args.seed if args.seed is not None else bootstrap_seed(cfg)
    doc = microcrack_statistics(
        traces_path=args.traces, out_dir=args.out, areas_path=args.areas,
        areas_raster_path=args.areas_raster, pixel_size=pixel_size,
        trace_format=settings.traces_format, unit=settings.traces_unit, mineral=args.mineral,
        section=args.section, skip_bad_records=args.skip_bad_lines, polyline=args.polyline,
        n_bootstrap=settings.bootstrap_samples, seed=seed, min_fit_count=settings.min_fit_count,
        figures=not args.no_figures, mineral_map=mineral_map)
    skipped = doc["input"]["skipped"]
    if skipped["total"]:
        kinds = ", ".join(f"{k} {v}" for k, v in skipped.items() if k != "total")
        print(f"skipped {skipped['total']} bad records ({kinds})")
    for name, block in doc["minerals"].items():
        if block["count"]:
            p21 = block["p21_per_mm"]
            print(f"{name}: {block['count']} traces ({block['percent']:.2f} %), "
                  f"L = {block['total_length_mm']:.4g} mm, A = {block['area_mm2']:.4g} mm2, "
                  f"P21 = {p21:.4g} /mm" if p21 is not None else f"{name}: no area")
    print(f"wrote {args.out}/stats.json")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``egbm stats`` on its own (``python -m egbm.thinsection.cli stats ...``), independent of
    the other stages' commands; bad input prints the message and returns 2 like ``egbm``."""
    import argparse
    import sys

    parser = argparse.ArgumentParser(prog="egbm")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    from egbm.diagnostics import one_line, set_command

    set_command(args.command)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"egbm {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

"""``egbm build ...``: packing, EGBM, VGBM, variants and specimen figures.

Units at this edge are the config's (mm, MPa via the config, degrees); everything is
converted to SI before the package functions are called.
"""

from __future__ import annotations

from pathlib import Path

from egbm.io import read_json


def register(sub) -> None:
    p = sub.add_parser("build", help="specimen generation: packing, EGBM, VGBM, variants, figures")
    b = p.add_subparsers(dest="build_command", metavar="WHAT", required=True)

    pk = b.add_parser("packing", help="material genesis of the carved SCB packing (shared by all specimens)")
    pk.add_argument("--out", required=True, help="packing NPZ to write")
    pk.add_argument("--config", default=None, help="config YAML for scb.* and particles.* (overridden by flags)")
    pk.add_argument("--r-min-mm", type=float, default=None, help="minimum radius (mm; paper 0.09)")
    pk.add_argument("--size-ratio", type=float, default=None, help="R_max / R_min (paper 2.0)")
    pk.add_argument("--diameter-mm", type=float, default=None, help="SCB diameter D (mm; paper 50)")
    pk.add_argument("--notch-length-mm", type=float, default=None, help="notch length a (mm; paper 12.5)")
    pk.add_argument("--notch-width-mm", type=float, default=None,
                    help="notch slot width (mm; default from config, else 2 mean particle diameters)")
    pk.add_argument("--porosity", type=float, default=0.16, help="initial box porosity (P&C 2004: 0.16)")
    pk.add_argument("--isotropic-stress-mpa", type=float, default=0.1, help="target isotropic stress (MPa)")
    pk.add_argument("--seed", type=int, default=None, help="seed (default config seeds.packing)")
    pk.add_argument("--grading-fine-half-width-mm", type=float, default=None,
                    help="graded packing: half width of the fine zone about the ligament x = 0 (mm); "
                         "give all three --grading-* flags or none (default config particles.grading, "
                         "else no grading)")
    pk.add_argument("--grading-transition-mm", type=float, default=None,
                    help="graded packing: width of the half-cosine rise of the size scale (mm)")
    pk.add_argument("--grading-coarse-factor", type=float, default=None,
                    help="graded packing: radius factor far from the ligament (>= 1)")
    pk.set_defaults(func=_packing)

    def common(q):
        q.add_argument("--packing", required=True, help="packing NPZ from `egbm build packing`")
        q.add_argument("--out", required=True, help="model NPZ to write (docs/model-format.md)")
        q.add_argument("--config", required=True, help="config YAML (microparameters, dfn, scb.span_mm)")
        q.add_argument("--stats", default=None, help="thin-section stats.json (needed unless --no-dfn)")
        q.add_argument("--specimen", default=None, help="specimen id stored in the model")
        q.add_argument("--seed", type=int, default=None, help="seed (default from config seeds)")
        q.add_argument("--no-dfn", action="store_true", help="build without the DFN")
        q.add_argument("--alpha-m", type=float, default=None, help="weakening factor (default config dfn)")
        q.add_argument("--dfn-minerals", default=None, help="comma-separated minerals with a DFN")
        q.add_argument("--report", default=None, help="also write the meta (achieved vs target) as JSON")
        q.add_argument("--figure", default=None, help="also draw the specimen map (PNG)")

    eg = b.add_parser("egbm", help="image-based model from a photo window")
    common(eg)
    eg.add_argument("--grains", required=True, help="grains.npz of the imaging stage")
    eg.add_argument("--boundaries", required=True, help="boundaries.csv or fabric.geojson of the imaging stage")
    eg.add_argument("--centre-mm", type=float, nargs=2, required=True, metavar=("X", "Y"),
                    help="photo position of the centre of the flat edge (mm from the left and top edges)")
    eg.add_argument("--rotation-deg", type=float, default=0.0, help="window rotation (deg)")
    eg.set_defaults(func=_egbm)

    vg = b.add_parser("vgbm", help="Voronoi (power-diagram) model matching a Table A2 composition")
    common(vg)
    vg.add_argument("--composition", required=True,
                    help="a key of config voronoi.compositions (e.g. VGBM-1) or 'quartz=64.75,kfeldspar=...'")
    vg.add_argument("--grain-sizes", required=True,
                    help="JSON with per-mineral lognormal equivalent diameters (imaging summary.json, or "
                         "{mineral: {mu, sigma}} in ln m)")
    vg.add_argument("--composition-from-grain-map", action="store_true",
                    help="take the composition from --grain-sizes (an `egbm grains analyse` grain_sizes.json, "
                         "composition_pct) instead of --composition; --composition then only names the row")
    vg.set_defaults(func=_vgbm)

    va = b.add_parser("variant", help="DFN-off or alpha_m variant of a model file")
    va.add_argument("--model", required=True)
    va.add_argument("--out", required=True)
    g = va.add_mutually_exclusive_group(required=True)
    g.add_argument("--dfn-off", action="store_true")
    g.add_argument("--alpha-m", type=float)
    va.set_defaults(func=_variant)

    ca = b.add_parser("calibrated", help="a built model with the calibrated factors applied "
                                         "(docs/calibration.md)")
    ca.add_argument("--model", required=True, help="model built from the configured parameter set")
    ca.add_argument("--calibration", default=None,
                    help="calibration.json of `egbm calibrate` (omit: the model unchanged)")
    ca.add_argument("--out", required=True)
    ca.set_defaults(func=_calibrated)

    fm = b.add_parser("map", help="map of minerals, grain boundaries (smooth joints) and DFN traces")
    fm.add_argument("--model", required=True)
    fm.add_argument("--out", required=True)
    fm.set_defaults(func=_map)

    f13 = b.add_parser("figure13", help="paper Figure 13: an EGBM beside a VGBM")
    f13.add_argument("--egbm", required=True)
    f13.add_argument("--vgbm", required=True)
    f13.add_argument("--out", required=True)
    f13.set_defaults(func=_figure13)


def _config(path):
    from egbm.config import load_config

    return load_config(path)


def _packing(args) -> int:
    from egbm.specimen import make_packing

    cfg = _config(args.config) if args.config else {}
    scb, parts = cfg.get("scb", {}), cfg.get("particles", {})

    def pick(flag, section, key, what):
        value = flag if flag is not None else section.get(key)
        if value is None:
            raise ValueError(f"build packing: {what} not given (flag or config key)")
        return float(value)

    r_min = pick(args.r_min_mm, parts, "r_min_mm", "--r-min-mm / particles.r_min_mm") * 1e-3
    ratio = pick(args.size_ratio, parts, "size_ratio", "--size-ratio / particles.size_ratio")
    diameter = pick(args.diameter_mm, scb, "diameter_mm", "--diameter-mm / scb.diameter_mm") * 1e-3
    notch = pick(args.notch_length_mm, scb, "notch_length_mm", "--notch-length-mm / scb.notch_length_mm") * 1e-3
    width = args.notch_width_mm if args.notch_width_mm is not None else scb.get("notch_width_mm")
    width = float(width) * 1e-3 if width is not None else 2 * (r_min + r_min * ratio)  # two mean diameters
    seed = args.seed if args.seed is not None else cfg.get("seeds", {}).get("packing", 0)
    grading = _grading(args, parts, where=args.config)
    pk = make_packing(args.out, r_min=r_min, r_max=r_min * ratio, radius=diameter / 2, notch_length=notch,
                      notch_width=width, seed=int(seed), porosity=args.porosity,
                      isotropic_stress=args.isotropic_stress_mpa * 1e6,
                      thickness=float(scb.get("thickness_m", 1.0)), grading=grading)
    m = pk.meta
    graded = ""
    if grading is not None:
        zones = m["grading_diagnostics"]
        graded = (f", graded (fine {zones['fine_zone']['n_particles']}, coarse "
                  f"{zones['coarse_zone']['n_particles']} particles)")
    print(f"{args.out}: {m['n_particles']} particles, {m['n_contacts']} contacts, porosity "
          f"{m['specimen_porosity']:.4f}, stress {m['isotropic_stress_pa'] / 1e6:.3g} MPa, "
          f"{m['genesis_seconds']:.1f} s{graded}")
    return 0


_GRADING_KEYS = (("fine_half_width_mm", "grading_fine_half_width_mm", 1e-3),
                 ("transition_mm", "grading_transition_mm", 1e-3),
                 ("coarse_factor", "grading_coarse_factor", 1.0))


def _grading(args, parts, *, where):
    """The packing grading from the three --grading-* flags, else config particles.grading, else None
    (also for coarse factor 1: uniform)."""
    from egbm.specimen.genesis import Grading

    flags = {key: getattr(args, attr) for key, attr, _ in _GRADING_KEYS}
    given = [key for key, value in flags.items() if value is not None]
    if given:
        if len(given) < len(flags):
            missing = [f"--{attr.replace('_', '-')}" for key, attr, _ in _GRADING_KEYS if flags[key] is None]
            raise ValueError(f"build packing: the --grading-* flags go together; missing {', '.join(missing)}")
        values, source = flags, "--grading-* flags"
    else:
        section = parts.get("grading")
        if section is None:
            return None
        source = f"{where}: particles.grading"
        if not isinstance(section, dict):
            raise ValueError(f"{source}: expected a mapping with keys "
                             f"{', '.join(k for k, _, _ in _GRADING_KEYS)}, got {section!r}")
        missing = [key for key, _, _ in _GRADING_KEYS if section.get(key) is None]
        unknown = sorted(set(section) - {key for key, _, _ in _GRADING_KEYS})
        if missing or unknown:
            raise ValueError(f"{source}: missing keys {missing}, unknown keys {unknown}; expected "
                             f"{', '.join(k for k, _, _ in _GRADING_KEYS)}")
        values = section
    try:
        si = {key: float(values[key]) * factor for key, _, factor in _GRADING_KEYS}
        if si["coarse_factor"] == 1.0:  # factor 1 is the uniform packing, whatever the widths
            return None
        return Grading(fine_half_width=si["fine_half_width_mm"], transition=si["transition_mm"],
                       coarse_factor=si["coarse_factor"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: {exc}") from None


def _dfn_settings(args, cfg):
    d = cfg.get("dfn", {})
    minerals = args.dfn_minerals.split(",") if args.dfn_minerals else d.get("minerals", ["quartz"])
    return {"enabled": (not args.no_dfn) and bool(d.get("enabled", True)),
            "alpha_m": float(args.alpha_m if args.alpha_m is not None else d.get("weakening_factor", 0.8)),
            "minerals": [m.strip() for m in minerals]}




def _common(args):
    from egbm.specimen.params import params_for_config

    cfg = _config(args.config)
    # microparameters.parameter_set names Table A1 (the config's block) or a calibrated set.
    params = params_for_config(cfg, where=str(args.config))
    dfn = _dfn_settings(args, cfg)
    stats = read_json(args.stats, "thin-section stats") if args.stats else None
    if dfn["enabled"] and stats is None:
        raise ValueError("build: --stats is required unless --no-dfn")
    span = float(cfg["scb"]["span_mm"]) * 1e-3 if "scb" in cfg else None
    return cfg, params, dfn, stats, span


def _finish(args, meta) -> int:
    if args.figure:
        from egbm.specimen.figures import specimen_map

        specimen_map(args.out, args.figure)
    d = meta["dfn"]
    p21 = ", ".join(f"{k} {v['achieved_p21_per_m'] / 1e3:.3f}/mm (target {v['target_p21_per_m'] / 1e3:.3f})"
                    for k, v in d.get("per_mineral", {}).items())
    c = meta["counts"]
    dfn_text = "off" if not d["enabled"] else f"{p21}, {d['n_weakened']} bonds weakened"
    print(f"{args.out}: {c['n_particles']} particles, {c['n_parallel_bonds']} parallel bonds, "
          f"{c['n_smooth_joints']} smooth joints, {c['n_grains']} grains; DFN {dfn_text}; "
          f"{meta['build_seconds']:.1f} s")
    return 0


def _egbm(args) -> int:
    from egbm.specimen import build_egbm

    cfg, params, dfn, stats, span = _common(args)
    seed = args.seed if args.seed is not None else cfg["seeds"]["dfn"]
    meta = build_egbm(args.out, packing=args.packing, grains_npz=args.grains, boundaries=args.boundaries,
                      centre_m=(args.centre_mm[0] * 1e-3, args.centre_mm[1] * 1e-3),
                      rotation_deg=args.rotation_deg, params=params, dfn_stats=stats, dfn=dfn, seed=int(seed),
                      specimen=args.specimen or Path(args.out).stem, span=span, report_json=args.report)
    return _finish(args, meta)


def _vgbm(args) -> int:
    from egbm.specimen import build_vgbm

    cfg, params, dfn, stats, span = _common(args)
    comps = cfg.get("voronoi", {}).get("compositions", {})
    if args.composition in comps:
        comp = comps[args.composition]
    else:
        try:
            comp = {k.strip(): float(v) for k, v in (item.split("=") for item in args.composition.split(","))}
        except ValueError:
            raise ValueError(f"--composition {args.composition!r}: expected a key of voronoi.compositions "
                             f"({sorted(comps)}) or 'quartz=..,kfeldspar=..,plagioclase=..,biotite=..'") from None
    from egbm.specimen.vgbm import grain_size_stats_from_summary

    size_data = read_json(args.grain_sizes, "grain-size statistics")
    sizes = grain_size_stats_from_summary(size_data, where=str(args.grain_sizes))
    if args.composition_from_grain_map:
        comp = size_data.get("composition_pct") if isinstance(size_data, dict) else None
        if not isinstance(comp, dict):
            raise ValueError(f"{args.grain_sizes}: no composition_pct; expected the grain_sizes.json of "
                             "`egbm grains analyse` with --composition-from-grain-map")
    seed = args.seed if args.seed is not None else cfg["seeds"]["voronoi"]
    tol = float(cfg.get("voronoi", {}).get("composition_tolerance_pct", 0.5))
    meta = build_vgbm(args.out, packing=args.packing, composition=comp, grain_size_stats=sizes, params=params,
                      dfn_stats=stats, dfn=dfn, seed=int(seed), specimen=args.specimen or Path(args.out).stem,
                      tolerance_pct=tol, span=span, report_json=args.report)
    return _finish(args, meta)


def _calibrated(args) -> int:
    from egbm.experiments.calibration import apply_calibration

    f = apply_calibration(args.model, args.out, calibration=args.calibration)
    print(f"{args.out}: bond strengths x {f['strength']:.5g}, moduli x {f['modulus']:.5g} "
          f"({f['source']})")
    return 0


def _variant(args) -> int:
    from egbm.specimen import make_variant

    meta = make_variant(args.out, model=args.model, alpha_m=args.alpha_m, dfn_off=args.dfn_off)
    print(f"{args.out}: variant {meta['variant']} of {args.model}")
    return 0


def _map(args) -> int:
    from egbm.specimen.figures import specimen_map

    specimen_map(args.model, args.out)
    print(args.out)
    return 0


def _figure13(args) -> int:
    from egbm.specimen.figures import figure13

    figure13(args.egbm, args.vgbm, args.out)
    print(args.out)
    return 0

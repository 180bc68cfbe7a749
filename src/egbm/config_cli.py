"""``egbm config check FILE``: validate a config file against the workflow's schema."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("config", help="check a config file against the schema")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    check = csub.add_parser("check", help="validate FILE (plus optional overlays) and print the resolved config")
    check.add_argument("file", help="config YAML (e.g. config/config.yaml)")
    check.add_argument("overlays", nargs="*", help="overlay YAMLs applied in order (e.g. a profile)")
    check.add_argument("--specimens", default=None, help="specimen sheet TSV to validate too")
    check.set_defaults(func=_check)


def _check(args) -> int:
    from egbm.config import load_config, load_specimens

    cfg = load_config(args.file, *args.overlays)
    n = ""
    if args.specimens:
        sheet = load_specimens(args.specimens, cfg)
        n = f", {len(sheet)} specimens"
    print(f"{args.file}: valid{n}")
    return 0

"""Mineral codes and names, fixed everywhere in egbm (rasters, model files, tables)."""

OUTSIDE = 0
QUARTZ = 1
KFELDSPAR = 2
PLAGIOCLASE = 3
BIOTITE = 4

#: code -> name, in code order
NAMES: dict[int, str] = {QUARTZ: "quartz", KFELDSPAR: "kfeldspar", PLAGIOCLASE: "plagioclase", BIOTITE: "biotite"}
#: name -> code
CODES: dict[str, int] = {name: code for code, name in NAMES.items()}
#: display labels for figures
LABELS: dict[str, str] = {"quartz": "Quartz", "kfeldspar": "K-feldspar", "plagioclase": "Plagioclase", "biotite": "Biotite"}
#: colours used in every figure (paper Figure 5: pink K-feldspar, light yellow plagioclase, dark grey quartz, black biotite)
COLOURS: dict[str, str] = {"quartz": "#6e6e6e", "kfeldspar": "#f2a6b3", "plagioclase": "#f5ecc2", "biotite": "#111111"}


def code_of(name: str, *, where: str = "") -> int:
    """Return the code of a mineral name; raise ValueError naming ``where`` for unknown ones."""
    key = str(name).strip().lower().replace("-", "").replace("_", "").replace(" ", "")
    aliases = {"q": "quartz", "qz": "quartz", "qtz": "quartz", "ksp": "kfeldspar", "kfs": "kfeldspar",
               "alkalifeldspar": "kfeldspar", "pl": "plagioclase", "plag": "plagioclase", "bi": "biotite",
               "bt": "biotite"}
    key = aliases.get(key, key)
    if key not in CODES:
        loc = f"{where}: " if where else ""
        raise ValueError(f"{loc}unknown mineral {name!r}; expected one of {sorted(CODES)}")
    return CODES[key]

"""Shared constants of the grain-map tests."""

#: Table A2, VGBM-1 (percent)
VGBM_1 = {"quartz": 64.75, "kfeldspar": 18.17, "plagioclase": 11.54, "biotite": 5.54}

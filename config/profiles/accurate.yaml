# Accurate profile: the SCB loading that the fidelity study (docs/fidelity.md) found within about
# 2 % of its slow-loading reference at paper resolution (EGBM-1: 41.0 kN against 40.0 kN at
# 0.005 m/s), at about 1.7x the steps of the default profile. Use it for numbers you report.
loading:
  rate_m_s: 0.01
dem:
  damping: 0.3

# Accurate profile: the converged reference loading of the fidelity study (docs/fidelity.md):
# half the default rate and real masses (no per-particle density scaling). P_max moves by
# 0.3 % against the default profile at paper resolution, at about 4x its steps.
loading:
  rate_m_s: 0.0025
dem:
  mass_scaling_quantile: null

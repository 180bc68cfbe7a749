# Quick profile: a coarse overlay used by tests and CI (same study, cheaper numerics).
# Only fidelity knobs change here; the physics (Table A1) is the paper's.
particles:
  r_min_mm: 0.36          # 4x the paper's radius: ~1,300 particles in the SCB model
imaging:
  simplify_tolerance_px: 2.0
scb:
  loading_cap_half_width_mm: 2.0   # about two coarse particle diameters
loading:
  rate_m_s: 0.02
  min_cracks: 5
  max_displacement_mm: 0.1
  record_every_steps: 50
  checkpoint_every_steps: 5000
thinsection:
  bootstrap_samples: 50
ablation:
  alpha_sweep:
    values: [0.0, 0.8]
    specimens: [EGBM-4]

# egbm: the study as the paper ran it ("paper profile").
# Units are the paper's (mm, MPa, GPa, degrees); egbm converts them to SI once, when loaded.
# Every key is validated against workflow/schemas/config.schema.yaml before any job runs.
# Overlays in config/profiles/ (e.g. quick.yaml) change only fidelity knobs.

# Seeds of every random choice (integers). Same config => same results.
seeds:
  synth_thinsections: 2024   # stand-in thin-section traces
  packing: 11                # material genesis (one packing per particle-size setting)
  dfn: 23                    # DFN trace placement (per specimen: this + the sheet's seed offset, else + a hash of its id)
  voronoi: 31                # Voronoi tessellations of the VGBMs (per specimen, as for dfn)
  bootstrap: 41              # bootstrap confidence intervals (thin-section fits, statistics)

# Photographs of the specimen surfaces (paper section 2; Table 1). One entry per photograph.
# `file` is where the photo lives; when `synthetic` is present the workflow generates a stand-in
# there (the paper's photos are not public). To use a real photo: set `file`, drop `synthetic`.
photos:
  granite-1:
    file: resources/photos/granite-1.png
    pixel_size_mm: 0.05          # mm per pixel (calibrated with the scale beside the specimen)
    thresholds:                  # Table 1, specimen 1 (CIE L*a*b*, L* 0-100)
      L_biotite_quartz: 28       # L* below: biotite
      L_quartz_feldspar: 55      # L* from here up: feldspars
      b_kfeldspar: 10.5          # among feldspars, b* from here up: K-feldspar
    synthetic: {seed: 101, index: 1, composition: {quartz: 44.0, kfeldspar: 27.0, plagioclase: 19.0, biotite: 10.0}}  # percent
  granite-2:
    file: resources/photos/granite-2.png
    pixel_size_mm: 0.05
    thresholds: {L_biotite_quartz: 27, L_quartz_feldspar: 50, b_kfeldspar: 11.5}   # Table 1, specimen 2
    synthetic: {seed: 102, index: 2, composition: {quartz: 38.0, kfeldspar: 28.0, plagioclase: 20.0, biotite: 14.0}}
  granite-3:
    file: resources/photos/granite-3.png
    pixel_size_mm: 0.05
    thresholds: {L_biotite_quartz: 27, L_quartz_feldspar: 58, b_kfeldspar: 12.0}   # Table 1, specimen 3
    synthetic: {seed: 103, index: 3, composition: {quartz: 60.0, kfeldspar: 22.0, plagioclase: 11.0, biotite: 7.0}}
  granite-4:
    file: resources/photos/granite-4.png
    pixel_size_mm: 0.05
    thresholds: {L_biotite_quartz: 28, L_quartz_feldspar: 60, b_kfeldspar: 10.5}   # Table 1, specimen 4
    synthetic: {seed: 104, index: 4, composition: {quartz: 52.0, kfeldspar: 25.0, plagioclase: 15.0, biotite: 8.0}}

# Image processing (paper sections 2.3-2.4).
imaging:
  median_radius_px: 5            # median filter radius r (kernel 2r+1 = 11 px), section 2.3
  min_speck_area_px: 400         # connected regions smaller than this (px) are reassigned to the dominant neighbour
  simplify_tolerance_px: 1.5     # path simplification tolerance ("optimise paths"), px
  auto_thresholds: true          # also compute automatic thresholds and report them beside Table 1's

# Thin-section microcrack data (paper section 3; Table 2; Figure 7).
thinsection:
  traces: resources/thinsections/traces.csv   # section, mineral, x1, y1, x2, y2
  traces_format: csv             # csv | fracpaq | geojson
  traces_unit: mm                # mm | m | um
  areas: resources/thinsections/areas.csv     # section, mineral, area_mm2
  synthetic: true                # generate stand-ins at those paths (the paper's traces are not public)
  bootstrap_samples: 500         # resamples for the fit confidence intervals

# SCB geometry, numerical model (Table 3, "numerical value" column).
scb:
  diameter_mm: 50.0              # D = 2R
  notch_length_mm: 12.5          # a (beta = a/R = 0.5)
  notch_width_mm: 0.6            # slot width (at least two mean particle diameters)
  span_mm: 30.0                  # s, distance between the support rollers (s/2R = 0.6)
  thickness_m: 1.0               # B, PFC2D unit thickness (m)
  roller_radius_mm: 2.0          # radius of the loading and support rollers
  loading_cap_half_width_mm: 1.0 # particles within this half width under the loading roller move rigidly with it
                                 # (a seated roller; without it the top particle crushes first: docs/decisions/experiments.md)

# Particles (Table A1).
particles:
  r_min_mm: 0.09                 # minimum particle radius
  size_ratio: 2.0                # R_max / R_min (radii uniform in [R_min, R_max])

# Microparameters (Table A1, as printed). Per mineral, then the smooth joints on grain boundaries.
microparameters:
  minerals:
    quartz:      {density_kg_m3: 2650, friction: 1.2, contact_kn_ks: 1.0, contact_modulus_gpa: 64, pb_radius_multiplier: 1.0, pb_kn_ks: 1.0, pb_modulus_gpa: 64, pb_tensile_mpa: 39.1, pb_cohesion_mpa: 39.1, pb_friction_deg: 30}
    kfeldspar:   {density_kg_m3: 2600, friction: 1.2, contact_kn_ks: 1.6, contact_modulus_gpa: 40, pb_radius_multiplier: 1.0, pb_kn_ks: 1.6, pb_modulus_gpa: 40, pb_tensile_mpa: 37.6, pb_cohesion_mpa: 37.6, pb_friction_deg: 30}
    plagioclase: {density_kg_m3: 2600, friction: 1.2, contact_kn_ks: 1.7, contact_modulus_gpa: 52, pb_radius_multiplier: 1.0, pb_kn_ks: 1.7, pb_modulus_gpa: 52, pb_tensile_mpa: 37.6, pb_cohesion_mpa: 37.6, pb_friction_deg: 30}
    biotite:     {density_kg_m3: 2850, friction: 1.2, contact_kn_ks: 1.1, contact_modulus_gpa: 24, pb_radius_multiplier: 1.0, pb_kn_ks: 1.1, pb_modulus_gpa: 24, pb_tensile_mpa: 36.0, pb_cohesion_mpa: 36.0, pb_friction_deg: 30}
  pb_moment_contribution: 1.0    # beta-bar (mcf); not in Table A1, P&C 2004 value
  smooth_joint:
    normal_stiffness_factor: 0.6 # k_n^sj = 0.6 x mean parallel-bond k_n per area of the two minerals
    shear_stiffness_factor: 0.8  # k_s^sj = 0.8 x mean parallel-bond k_s per area
    tensile_mpa: 14.0
    cohesion_mpa: 13.0
    friction_deg: 30.0           # bonded shear strength
    friction_coefficient: 1.2    # sliding friction after failure
  parameter_set: table_a1        # table_a1 (as printed) or the path of a calibrated set (results/calibration/parameters.yaml)

# DFN of initial microcracks (paper section 4.2, step 4).
dfn:
  enabled: true
  minerals: [quartz]             # minerals that receive a DFN (paper: quartz only)
  weakening_factor: 0.8          # alpha_m: tensile strength and cohesion x alpha_m on crossing bonds

# DEM numerics (contact-laws.md section 3). Fidelity knobs: see docs/fidelity.md.
dem:
  damping: 0.7                   # local damping coefficient alpha
  timestep_safety: 0.8           # fraction of the critical time step; 0.8 halves the cost of 0.4 at <= 0.5 % K_IC change (docs/fidelity.md)
  density_scale: 1.0             # uniform mass scaling factor (1 = real density)
  damping_memory_transits: 3.0   # relative local damping: sign from v minus its running mean over 3 wave transits; 0 = PFC's classic law,
                                 # whose drag fails the quasi-static check by 11-21 % (docs/decisions/dem.md)
  mass_scaling_quantile: 0.5     # per-particle density scaling: each particle's stable step lifted to the median (2x the step,
                                 # +20 % mass, P_max within 0.3 %; 0.8 is 4.8 % off on VGBM-1); null: off
  boundary_contact_modulus_gpa: 64.0  # E* of roller and platen contacts: k_n = 2 t E*, k_s = k_n (quartz's contact modulus)
  threads: 1                     # numba threads per DEM run; on a cluster raise it (docs/slurm.md)

# SCB loading (paper Figure 10).
loading:
  rate_m_s: 0.005                # loading-roller velocity (m/s); within 0.3 % of P_max at 0.0025 m/s at paper resolution (docs/fidelity.md)
  static_start_fraction: 0.95    # solve the elastic phase statically, start the explicit run at 0.95 x the predicted first-break
                                 # load P1 (docs/decisions/dem.md); against 0.9: P_max +0.03 to +0.09 %, 6,000-8,000 fewer steps
                                 # per run at paper resolution (docs/fidelity.md); null/false: explicit from zero (the fidelity knob)
  static_jump_fraction: null     # e.g. 0.9: after a break, once the run has been quiet for 3 wave transits with the load
                                 # rising, solve statically from the current state and jump to 0.9 x the predicted travel to the
                                 # next break. Off: in the whole study (2026-12-18, 35 runs) 8 jumps saved 192,400 of 2.61 M
                                 # explicit steps, and the 72 solves (64 declined) cost more time than that (docs/fidelity.md)
  post_peak_rate_factor: 1.0     # after the peak (load below 0.8 P_max) the roller speeds up to this multiple of the rate;
                                 # 1: one rate to the end (docs/fidelity.md measures 4: K_IC, CIT unchanged by construction)
  fast_rate_m_s: null            # optional fast elastic phase at this velocity until the first break (null: none)
  switch_at: crack               # end of the fast phase: first bond break (crack) or a load fraction (load)
  ramp_transits: 5               # velocity ramps up from 0 over this many wave transit times (no start-up shock)
  min_cracks: 20                 # breaks needed before the post-peak stop rule may fire
  quasi_static_tolerance: 0.02   # |P - (S_left + S_right)| / P allowed at the peak (reported per run)
  stop_post_peak_fraction: 0.2   # stop when the load has fallen below this fraction of P_max after the peak (the main crack
                                 # then crosses most of the ligament, as in Figure 14; 0.7 stops it after ~1 mm)
  max_displacement_mm: 0.05      # hard stop on roller travel (the peak comes at about 0.01-0.03 mm)
  record_every_steps: 200        # history sampling interval (steps)
  checkpoint_every_steps: 20000  # checkpoint interval (steps)

# Measurement circles (Figure 16).
circles:
  diameter_mm: 1.25
  column_offsets_mm: [-1.25, 0.0, 1.25]   # three columns from the notch tip to the top
  support_columns: true                   # two more columns above the supports

# Specimen sheet (16 EGBM windows + 3 VGBMs).
specimens: config/specimens.tsv

# Voronoi GBMs (Appendix A3; Table A2 mineral contents in percent).
voronoi:
  compositions:
    VGBM-1: {quartz: 64.75, kfeldspar: 18.17, plagioclase: 11.54, biotite: 5.54}
    VGBM-2: {quartz: 37.38, kfeldspar: 26.03, plagioclase: 20.65, biotite: 15.94}
    VGBM-3: {quartz: 59.02, kfeldspar: 27.91, plagioclase: 6.12, biotite: 6.95}
  composition_tolerance_pct: 0.5
  # Where each VGBM's per-mineral grain-size law (and composition) comes from:
  #   thinsections: the Appendix A3 analysis of grain_maps.<VGBM> (crystals, as under crossed polars)
  #   photos: the photographs' colour regions (results/imaging/grain_sizes.json) with compositions above
  grain_sizes_from: thinsections
  edge_rule: miles_lantuejoul     # crystals cut by the section edge: miles_lantuejoul | excluded | all
  bootstrap_samples: 500          # resamples for the lognormal CIs
  # One labelled grain map per VGBM (label PNG/TIFF + <stem>.minerals.csv, GeoJSON or .shp polygons;
  # docs/grain-maps.md). `synthetic` generates a stand-in with the Table A2 row above; for your own
  # thin sections set `file` (and pixel_size_mm or unit_mm) and drop `synthetic`.
  grain_maps:
    VGBM-1: {file: resources/grainmaps/VGBM-1.png, pixel_size_mm: 0.05, synthetic: {seed: 201}}
    VGBM-2: {file: resources/grainmaps/VGBM-2.png, pixel_size_mm: 0.05, synthetic: {seed: 202}}
    VGBM-3: {file: resources/grainmaps/VGBM-3.png, pixel_size_mm: 0.05, synthetic: {seed: 203}}

# DFN ablation and weakening-factor sweep (sections 5.3 and beyond).
ablation:
  dfn_off: [EGBM-1, EGBM-2, EGBM-3, EGBM-4, EGBM-5, EGBM-7, EGBM-10, EGBM-12, EGBM-14, EGBM-15]
  dfn_off_branch: true   # a DFN-off run continues from its DFN-on run's state before the first break of a weakened bond
                         # (until then both compute the same steps); its files are those of a run from the start
                         # (egbm.dem.branch, docs/fidelity.md); false: every DFN-off run from the start
  alpha_sweep:
    values: [0.0, 0.4, 0.8]
    specimens: [EGBM-4, EGBM-5, EGBM-14]
    in_study: false    # the paper runs alpha_m = 0.8 only (section 6 argues lower values would matter); the sweep,
                       # a third of the SCB job time (its alpha_m = 0 runs start explicitly, docs/fidelity.md), runs
                       # with `make alpha-sweep` (snakemake alpha_sweep); true adds it to `make run`

# Cracking-pattern classification (section 5.4, Figure 20).
classification:
  k_ic_lab_mpa_sqrt_m: 1.279     # laboratory K_IC used to normalise
  cutoff_rule: jenks             # jenks (1-D two-means natural split) | largest_gap | median | fixed
  bootstrap_samples: 2000        # resamples of the specimens for the per-specimen type stability
  k_norm_cutoff: 1.0             # used when cutoff_rule = fixed
  cit_cutoff: 0.5                # used when cutoff_rule = fixed
  sensitivity: 0.10              # cut-offs moved by +-10 % for the sensitivity table

# The paper's claims as tested statements (results/tables/claims.csv).
claims:
  fracture_zone_half_width_mm: 5.0   # quartz counted within this distance of the ligament (DFN-off claim)

# Calibration (section 5.1), the study's first stage: every study model takes the calibrated
# bond-strength factor (docs/calibration.md); enabled: false runs Table A1 as printed.
calibration:
  enabled: true
  specimen: EGBM-4
  k_ic_target_mpa_sqrt_m: 1.279
  tolerance: 0.02                # |K_IC - target| <= 2 % of the target: at paper resolution K_IC scatters by about
                                 # +-1.5 % under 1 % changes of the factor (2026-12-18: f 1.8841, 1.8917, 1.9035 gave
                                 # -1.0, -0.6, +1.6 %), so a 1 % tolerance chases that scatter for two more trials
  max_runs: 6                    # SCB trials at most before the search gives up
  trial_stop_fraction: 0.7       # trials pause at 0.7 P_max after the peak: K_IC needs only P_max, and P_max does not
                                 # depend on the stop rule (docs/fidelity.md); the study's runs go on to 0.2
  continue_trial: true           # the calibration specimen's study run goes on from the chosen trial's pause

# Fidelity study (a separate target: snakemake -c2 fidelity; docs/fidelity.md).
fidelity:
  # one EGBM of each cracking type of the default study's classification (types 1-4) and a VGBM
  specimens: [EGBM-1, EGBM-10, EGBM-3, EGBM-5, VGBM-1]
  base_r_min_mm: 0.18            # the knobs vary on this coarser model; particle size is itself a knob

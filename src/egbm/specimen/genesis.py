"""Material genesis of the SCB disk packing (contact-laws.md section 4; P&C 2004).

One packing per particle-size setting is built here and written to its own NPZ file, so that
every specimen (image-based or Voronoi) shares the same particles and differs only by its
microstructure, as in the paper.

The procedure is a frictionless quasi-static stand-in for PFC's genesis:

1. radii uniform in [R_min, R_max], enough disks to fill the bounding box of the SCB
   (x in [-R, R], y in [0, R]) at the initial porosity ``porosity`` (2-D P&C value 0.16);
2. uniform random centres, then FIRE minimisation of the overlap energy (unit contact
   stiffness) inside the rigid frictionless box: this is the compaction;
3. isotropic stress: all radii are scaled uniformly (a radius servo) until the mean stress,
   evaluated with the reference contact modulus, is within tolerance of ``isotropic_stress``;
4. floaters (fewer than ``min_contacts`` contacts, walls included) are grown in their cage
   (neighbours fixed, see :func:`_seat_floaters`) until they rest on three contacts with the
   target overlap; rattlers with no contact that no allowed growth seats are deleted (they
   carry no load, so no other contact changes);
5. the semicircle of radius R and the notch slot (flat edge at y = 0, centre at the origin,
   slot along +y up to y = a with a round tip of radius width/2) are carved by deleting the
   disks whose centres lie outside the semicircle or inside the slot.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from egbm.io import atomic_path, provenance
from egbm.specimen._relax_kernel import fire_relax

logger = logging.getLogger(__name__)

PACKING_FORMAT = "egbm-packing"
PACKING_VERSION = 1


@dataclass
class Packing:
    """A carved SCB disk packing.

    Attributes
    ----------
    pos : (N, 2) float64 ndarray
        Disk centres [m]; flat edge on y = 0, centre of the flat edge at the origin.
    radius : (N,) float64 ndarray
        Disk radii [m].
    contact_i, contact_j : (C,) int32 ndarray
        Pairs with gap <= ``gap_install`` after carving, i < j.
    geometry : dict
        ``radius_m``, ``notch_length_m``, ``notch_width_m``, ``notch_tip_radius_m``.
    meta : dict
        Genesis settings and diagnostics (porosity, stress, floaters, seed, timings).
    """

    pos: np.ndarray
    radius: np.ndarray
    contact_i: np.ndarray
    contact_j: np.ndarray
    geometry: dict
    meta: dict = field(default_factory=dict)

    @property
    def n_particles(self) -> int:
        return int(self.radius.size)


# --------------------------------------------------------------------------------------------
# geometry helpers


def inside_scb(points: np.ndarray, *, radius: float, notch_length: float, notch_width: float,
               notch_tip_radius: float | None = None) -> np.ndarray:
    """True for points inside the SCB outline (semicircle minus notch slot).

    Parameters
    ----------
    points : (M, 2) ndarray
        Points [m].
    radius, notch_length, notch_width : float
        R, a and slot width [m]; the slot runs along +y from y = 0 to y = a.
    notch_tip_radius : float, optional
        Radius of the round slot tip [m]; default ``notch_width / 2`` (a semicircular tip).
    """
    p = np.asarray(points, dtype=float)
    x, y = p[:, 0], p[:, 1]
    tip_r = notch_width / 2 if notch_tip_radius is None else float(notch_tip_radius)
    in_disk = (x * x + y * y <= radius * radius) & (y >= 0.0)
    half = notch_width / 2
    tip_centre_y = notch_length - tip_r
    in_slot = (np.abs(x) <= half) & (y <= tip_centre_y)
    # the tip: a rounded cap of radius tip_r whose apex is at y = a
    dx = np.maximum(np.abs(x) - (half - tip_r), 0.0)
    in_tip = (y > tip_centre_y) & (dx * dx + (y - tip_centre_y) ** 2 <= tip_r * tip_r)
    return in_disk & ~(in_slot | in_tip)


def contact_pairs(pos: np.ndarray, radius: np.ndarray, *, gap: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i < j) whose gap |x_j - x_i| - R_i - R_j is at most ``gap`` [m]."""
    tree = cKDTree(pos)
    pairs = tree.query_pairs(r=2 * float(radius.max()) + max(gap, 0.0), output_type="ndarray")
    if pairs.size == 0:
        return np.zeros(0, np.int32), np.zeros(0, np.int32)
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.linalg.norm(pos[j] - pos[i], axis=1)
    keep = d - radius[i] - radius[j] <= gap
    i, j = i[keep], j[keep]
    order = np.lexsort((j, i))
    return i[order].astype(np.int32), j[order].astype(np.int32)


# --------------------------------------------------------------------------------------------
# the frictionless relaxation (FIRE, Bitzek et al. 2006) in reduced units


class _Relaxer:
    """Overlap-energy minimiser for disks in a rigid box; lengths in units of the mean radius.

    Every ball-ball and ball-wall overlap delta contributes a force of magnitude delta (unit
    stiffness, unit mass): the static equilibrium it finds is the one a frictionless DEM would
    reach, and the forces are converted to stresses with the real stiffness afterwards.
    """

    def __init__(self, pos, radius, box):
        self.pos = np.ascontiguousarray(pos, dtype=np.float64)
        self.radius = np.ascontiguousarray(radius, dtype=np.float64)
        self.box = np.asarray(box, dtype=np.float64)
        self.skin = 0.3
        self._build()

    def _build(self):
        cutoff = 2 * self.radius.max() + self.skin
        pairs = cKDTree(self.pos).query_pairs(r=cutoff, output_type="ndarray").astype(np.int64)
        self.pi = np.ascontiguousarray(pairs[:, 0])
        self.pj = np.ascontiguousarray(pairs[:, 1])
        self.ref = self.pos.copy()

    def overlaps(self):
        """Touching pairs and their overlaps (reduced units), from a fresh pair list."""
        self._build()
        d = self.pos[self.pj] - self.pos[self.pi]
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        overlap = self.radius[self.pi] + self.radius[self.pj] - dist
        touching = overlap > 0
        return self.pi[touching], self.pj[touching], overlap[touching]

    def relax(self, *, ftol: float, max_steps: int) -> int:
        """FIRE until max |F| < ftol (reduced units); returns the steps taken."""
        self._build()  # radii may have changed since the last call
        vel = np.zeros_like(self.pos)
        state = np.array([0.1, 0.1, 0.0])
        done = 0
        while done < max_steps:
            steps, status = fire_relax(self.pos, vel, self.radius, self.pi, self.pj, self.box, self.ref,
                                       state, float(ftol), int(max_steps - done), 0.45 * self.skin)
            done += steps
            if status == 0:
                break
            if status == 1:
                self._build()
        return done

    def contact_counts(self):
        ci, cj, _ = self.overlaps()
        n = self.pos.shape[0]
        counts = np.bincount(ci, minlength=n) + np.bincount(cj, minlength=n)
        xmin, xmax, ymin, ymax = self.box
        r, p = self.radius, self.pos
        for wall_touch in (p[:, 0] - xmin < r, xmax - p[:, 0] < r, p[:, 1] - ymin < r, ymax - p[:, 1] < r):
            counts = counts + wall_touch
        return counts


def _independent(relaxer: _Relaxer, floaters: np.ndarray) -> np.ndarray:
    """Floaters of which no two are neighbours (greedy), so that each grows into its own cage."""
    tree = cKDTree(relaxer.pos)
    reach = 2 * float(relaxer.radius.max()) * 1.3
    is_floater = np.zeros(relaxer.pos.shape[0], bool)
    is_floater[floaters] = True
    taken = np.zeros_like(is_floater)
    chosen = []
    for f, nbs in zip(floaters, tree.query_ball_point(relaxer.pos[floaters], r=reach)):
        if not taken[nbs].any():
            chosen.append(f)
            taken[f] = True
    return np.asarray(chosen, dtype=np.int64)


def _seat_floaters(relaxer: _Relaxer, floaters: np.ndarray, *, min_contacts: int, overlap: float,
                   max_growth: float, k: int = 12, bisections: int = 30, descent: int = 60) -> None:
    """Grow each floater in its cage, neighbours held fixed, until it rests on ``min_contacts``.

    For a trial radius the floater is moved to the local minimum of its overlap energy with the
    (fixed) neighbours and walls; a bisection finds the largest radius at which that minimum is
    still overlap-free (the disk then touches its cage), and the floater gets that radius
    times (1 + ``overlap``) so that the contacts carry about the target overlap. All floaters are
    treated at once (vectorised); two neighbouring floaters are handled in later rounds.
    """
    pos, rad = relaxer.pos, relaxer.radius
    m = min(k + 1, pos.shape[0])
    _, idx = cKDTree(pos).query(pos[floaters], k=m)
    nb = idx[:, 1:]
    npos, nrad = pos[nb], rad[nb]  # (F, k, 2), (F, k)
    xmin, xmax, ymin, ymax = relaxer.box

    def settle(x, r, iters):
        for _ in range(iters):
            d = x[:, None, :] - npos
            dist = np.sqrt(np.einsum("fkj,fkj->fk", d, d))
            ov = np.maximum(r[:, None] + nrad - dist, 0.0)
            push = np.einsum("fk,fkj->fj", ov / np.maximum(dist, 1e-30), d)
            push[:, 0] += np.maximum(r - (x[:, 0] - xmin), 0) - np.maximum(r - (xmax - x[:, 0]), 0)
            push[:, 1] += np.maximum(r - (x[:, 1] - ymin), 0) - np.maximum(r - (ymax - x[:, 1]), 0)
            x = x + 0.3 * push
        d = x[:, None, :] - npos
        dist = np.sqrt(np.einsum("fkj,fkj->fk", d, d))
        gaps = dist - r[:, None] - nrad
        walls = np.column_stack([x[:, 0] - xmin - r, xmax - x[:, 0] - r, x[:, 1] - ymin - r, ymax - x[:, 1] - r])
        return x, np.concatenate([gaps, walls], axis=1)

    r0 = rad[floaters].copy()
    lo, hi = r0.copy(), r0 * (1 + max_growth)
    x_start = pos[floaters].copy()
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        _, gaps = settle(x_start.copy(), mid, descent)
        enough = np.sum(gaps <= 0, axis=1) >= min_contacts
        lo = np.where(enough, lo, mid)
        hi = np.where(enough, mid, hi)
    r_new = hi * (1 + overlap)
    x_new, gaps = settle(x_start.copy(), r_new, 4 * descent)
    seated = (np.sum(gaps <= 0, axis=1) >= min_contacts) & (gaps.min(axis=1) > -20 * overlap * r_new) \
        & (hi < r0 * (1 + max_growth) * (1 - 1e-9))
    relaxer.radius[floaters[seated]] = r_new[seated]
    relaxer.pos[floaters[seated]] = x_new[seated]


def _mean_stress(pos, radius, ci, cj, overlap_reduced, length_unit, area, modulus, thickness):
    """Mean stress [Pa] (compression positive) of ball-ball contacts with linear stiffness."""
    if ci.size == 0:
        return 0.0
    r1, r2 = radius[ci], radius[cj]
    kn = 2 * np.minimum(r1, r2) * thickness * modulus / (r1 + r2)  # N/m (radii in any unit)
    force = kn * overlap_reduced * length_unit
    branch = np.linalg.norm(pos[cj] - pos[ci], axis=1) * length_unit
    return float(np.sum(force * branch) / (2 * area * thickness))


# --------------------------------------------------------------------------------------------
# public API


def make_packing(out: str | Path | None = None, *, r_min: float, r_max: float, radius: float,
                 notch_length: float, notch_width: float, notch_tip_radius: float | None = None,
                 seed: int, porosity: float = 0.16, isotropic_stress: float = 1.0e5,
                 reference_modulus: float = 64e9, stress_tolerance: float = 0.25,
                 min_contacts: int = 3, max_floater_fraction: float = 0.01,
                 gap_install: float = 0.0, thickness: float = 1.0,
                 max_floater_rounds: int = 4, floater_growth: float = 0.25,
                 max_steps: int = 200000) -> Packing:
    """Build (and optionally write) the carved SCB packing.

    Parameters
    ----------
    out : path, optional
        Where to write the packing NPZ (see :func:`save_packing`); nothing is written if None.
    r_min, r_max : float
        Radius range [m]; radii uniform in [r_min, r_max] (paper 0.09e-3, 0.18e-3).
    radius : float
        SCB radius R [m] (paper 25e-3).
    notch_length, notch_width : float
        Notch length a along +y from the flat edge and slot width [m].
    notch_tip_radius : float, optional
        Round tip radius [m]; default ``notch_width / 2``.
    seed : int
        Random seed; same arguments and seed give an identical packing.
    porosity : float
        Initial porosity of the box fill (P&C 2004 2-D value 0.16).
    isotropic_stress : float
        Target mean stress sigma_0 [Pa] after compaction, evaluated with ``reference_modulus``.
    reference_modulus : float
        Contact modulus E* [Pa] used to turn overlaps into stress (quartz, 64 GPa).
    stress_tolerance : float
        Accepted relative deviation of the mean stress from ``isotropic_stress``.
    min_contacts : int
        A disk with fewer contacts (walls included) is a floater (2-D: 3).
    max_floater_fraction : float
        Stop the floater elimination below this fraction of floaters.
    gap_install : float
        Contacts are pairs with gap <= gap_install [m] (g_inst, default 0).
    thickness : float
        Out-of-plane thickness t [m].
    max_floater_rounds : int
        Rounds of floater seating (see :func:`_seat_floaters`).
    floater_growth : float
        Largest relative radius growth allowed for a floater; larger cages keep their floater.
    max_steps : int
        Limit of FIRE steps per relaxation.

    Returns
    -------
    Packing
    """
    if not 0 < r_min <= r_max:
        raise ValueError(f"make_packing: need 0 < r_min <= r_max, got r_min={r_min}, r_max={r_max}")
    if not 0 < notch_length < radius:
        raise ValueError(f"make_packing: notch_length ({notch_length} m) must lie in (0, radius={radius} m)")
    if not 0 < notch_width < radius:
        raise ValueError(f"make_packing: notch_width ({notch_width} m) must lie in (0, radius)")
    if r_max > radius / 10:
        raise ValueError(f"make_packing: r_max ({r_max} m) is too large for radius {radius} m "
                         "(expected at least ten particles across the radius)")
    if not 0 < porosity < 0.5:
        raise ValueError(f"make_packing: porosity {porosity} outside (0, 0.5)")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    box_area = 2 * radius * radius
    mean_area = np.pi * (r_min * r_min + r_min * r_max + r_max * r_max) / 3
    n_guess = int((1 - porosity) * box_area / mean_area * 1.05) + 16
    radii = rng.uniform(r_min, r_max, size=n_guess)
    n = int(np.searchsorted(np.cumsum(np.pi * radii**2), (1 - porosity) * box_area)) + 1
    radii = radii[:n]
    unit = float(radii.mean())
    r_red = radii / unit
    box = (-radius / unit, radius / unit, 0.0, radius / unit)
    pos = np.column_stack([rng.uniform(box[0] + r_red, box[1] - r_red),
                           rng.uniform(box[2] + r_red, box[3] - r_red)])
    relaxer = _Relaxer(pos, r_red.copy(), box)

    # target overlap (reduced) from sigma_0: sigma ~ (2(1-n)/pi) E* delta/R for a dense packing;
    # it sets the force tolerance, the servo measures the real stress.
    target_overlap = isotropic_stress / (2 * (1 - porosity) / np.pi * reference_modulus)
    ftol = max(0.1 * target_overlap, 1e-10)
    steps = relaxer.relax(ftol=1e-3, max_steps=max_steps)  # compaction
    phase_steps = {"compaction": int(steps)}
    servo_log: list[float] = []

    def stress() -> float:
        ci, cj, ov = relaxer.overlaps()
        return _mean_stress(relaxer.pos, relaxer.radius, ci, cj, ov, unit, box_area, reference_modulus,
                            thickness)

    def servo() -> int:
        # bracket the radius scale between a state below sigma_0 and one above it; a secant on
        # two jammed states (stress grows linearly with the scale above jamming), bisection
        # when one side is unjammed (zero stress)
        taken = 0
        scale = 1.0
        below: tuple[float, float] | None = None
        above: tuple[float, float] | None = None
        for _ in range(40):
            sigma = stress()
            servo_log.append(sigma)
            if abs(sigma - isotropic_stress) <= stress_tolerance * isotropic_stress:
                break
            if sigma > isotropic_stress:
                above = (scale, sigma)
            else:
                below = (scale, sigma)
            if above and below:
                if below[1] > 0:
                    new_scale = below[0] + (isotropic_stress - below[1]) * (above[0] - below[0]) / (above[1] - below[1])
                else:
                    new_scale = 0.5 * (below[0] + above[0])
            elif above:
                _, _, ov = relaxer.overlaps()
                new_scale = scale * (1 - 0.5 * float(ov.mean()) * (1 - isotropic_stress / sigma))
            else:
                new_scale = scale * (1 + max(4 * target_overlap, 2e-4))
            new_scale = float(np.clip(new_scale, scale * 0.99, scale * 1.01))
            relaxer.radius *= new_scale / scale
            scale = new_scale
            taken += relaxer.relax(ftol=ftol, max_steps=max_steps)
        return taken

    steps += servo()
    phase_steps["servo"] = int(steps) - phase_steps["compaction"]
    floater_rounds = 0
    for _round in range(max_floater_rounds):
        counts = relaxer.contact_counts()
        floaters = np.flatnonzero(counts < min_contacts)
        if floaters.size <= max_floater_fraction * n:
            break
        floater_rounds += 1
        floaters = _independent(relaxer, floaters)
        _seat_floaters(relaxer, floaters, min_contacts=min_contacts, overlap=target_overlap,
                       max_growth=floater_growth)
        if _round < max_floater_rounds - 1:
            # seated floaters add contacts: bring the stress back to sigma_0 (which may free a few)
            steps += servo()
    # rattlers that no allowed growth seats carry no load: deleting them changes no other contact
    counts = relaxer.contact_counts()
    loose = counts == 0
    n_deleted_rattlers = int(loose.sum())
    if n_deleted_rattlers:
        relaxer = _Relaxer(relaxer.pos[~loose], relaxer.radius[~loose], relaxer.box)
        n = relaxer.pos.shape[0]
    counts = relaxer.contact_counts()
    floater_fraction = float(np.mean(counts < min_contacts))
    sigma = stress()
    t_pack = time.perf_counter() - t0

    pos_m = relaxer.pos * unit
    rad_m = relaxer.radius * unit
    box_porosity = 1 - float(np.sum(np.pi * rad_m**2)) / box_area
    keep = inside_scb(pos_m, radius=radius, notch_length=notch_length, notch_width=notch_width,
                      notch_tip_radius=notch_tip_radius)
    pos_m, rad_m = pos_m[keep], rad_m[keep]
    ci, cj = contact_pairs(pos_m, rad_m, gap=gap_install)
    tip_r = notch_width / 2 if notch_tip_radius is None else float(notch_tip_radius)
    geometry = {"radius_m": float(radius), "notch_length_m": float(notch_length),
                "notch_width_m": float(notch_width), "notch_tip_radius_m": tip_r}
    spec_area = np.pi * radius**2 / 2 - _notch_area(notch_length, notch_width, tip_r)
    n_contacts = np.bincount(ci, minlength=rad_m.size) + np.bincount(cj, minlength=rad_m.size)
    gaps = (np.linalg.norm(pos_m[cj] - pos_m[ci], axis=1) - rad_m[ci] - rad_m[cj])
    meta = {
        "seed": int(seed), "r_min_m": float(r_min), "r_max_m": float(r_max),
        "initial_porosity": float(porosity), "box_porosity": box_porosity,
        "specimen_area_m2": float(spec_area),
        "specimen_porosity": 1 - float(np.sum(np.pi * rad_m**2)) / spec_area,
        "n_particles": int(rad_m.size), "n_contacts": int(ci.size),
        "coordination_number": float(2 * ci.size / max(rad_m.size, 1)),
        "isotropic_stress_target_pa": float(isotropic_stress), "isotropic_stress_pa": sigma,
        "reference_modulus_pa": float(reference_modulus),
        "mean_overlap_over_mean_radius": float(-gaps[gaps < 0].mean() / rad_m.mean()) if np.any(gaps < 0) else 0.0,
        "floater_fraction_before_carving": floater_fraction, "floater_rounds": int(floater_rounds),
        "deleted_rattlers": n_deleted_rattlers,
        "max_radius_after_floater_growth_m": float(rad_m.max()),
        "disks_with_fewer_than_min_contacts_after_carving": int(np.sum(n_contacts < min_contacts)),
        "fire_steps": int(steps), "fire_steps_by_phase": phase_steps, "servo_stress_history_pa": servo_log,
        "gap_install_m": float(gap_install), "thickness_m": float(thickness),
        "genesis_seconds": t_pack,
    }
    logger.info("genesis: %d particles, %d contacts, box porosity %.4f, stress %.3g Pa, %.1f s",
                rad_m.size, ci.size, box_porosity, sigma, t_pack)
    packing = Packing(pos_m, rad_m, ci, cj, geometry, meta)
    if out is not None:
        save_packing(out, packing)
    return packing


def _notch_area(length: float, width: float, tip_r: float) -> float:
    straight = width * (length - tip_r)
    flat_part = (width - 2 * tip_r) * tip_r
    return float(straight + flat_part + np.pi * tip_r**2 / 2)


def save_packing(path: str | Path, packing: Packing) -> None:
    """Write a packing as NPZ (``format`` = "egbm-packing", version 1), atomically."""
    meta = dict(packing.meta)
    meta.setdefault("provenance", provenance(seed=meta.get("seed")))
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(
                fh, format=np.array(PACKING_FORMAT), format_version=np.array(PACKING_VERSION),
                particle_pos=packing.pos, particle_radius=packing.radius,
                contact_i=packing.contact_i.astype(np.int32), contact_j=packing.contact_j.astype(np.int32),
                geometry_json=np.array(json.dumps(packing.geometry)), meta_json=np.array(json.dumps(meta)))


def load_packing(path: str | Path) -> Packing:
    """Read a packing written by :func:`save_packing`; refuse other files with a clear message."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: packing file not found")
    with np.load(path, allow_pickle=False) as z:
        fmt = str(z["format"]) if "format" in z else "<none>"
        ver = int(z["format_version"]) if "format_version" in z else -1
        if fmt != PACKING_FORMAT or ver != PACKING_VERSION:
            raise ValueError(f"{path}: format {fmt!r} version {ver}; expected {PACKING_FORMAT!r} "
                             f"version {PACKING_VERSION}")
        for key in ("particle_pos", "particle_radius", "contact_i", "contact_j"):
            if key not in z:
                raise ValueError(f"{path}: missing array {key!r}")
        return Packing(z["particle_pos"].astype(float), z["particle_radius"].astype(float),
                       z["contact_i"].astype(np.int32), z["contact_j"].astype(np.int32),
                       json.loads(str(z["geometry_json"])), json.loads(str(z["meta_json"])))

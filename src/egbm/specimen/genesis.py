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

Optional grading (:class:`Grading`, off by default): step 1 then draws the centres with a
density proportional to 1 / s(x)^2 and the radii as s(centre) x uniform[R_min, R_max], where
the size scale s(x) is 1 in a fine zone around the ligament (|x| <= fine half width) and rises
over a transition band to ``coarse_factor``. Steps 2 to 5 are unchanged (the servo scales all
radii by one factor, so it keeps the grading). Without grading the packing is bitwise the one
built before grading existed.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from egbm.formats.packing import read_packing_npz, write_packing_npz
from egbm.io import provenance
from egbm.specimen._relax_kernel import fire_relax

logger = logging.getLogger(__name__)



@dataclass(frozen=True)
class Grading:
    """Coarser particles away from the ligament above the notch (the vertical band around x = 0).

    The local size scale is ``s(x) = 1`` for ``|x| <= fine_half_width``, rises as a half cosine
    over ``transition`` and is ``coarse_factor`` beyond ``fine_half_width + transition``. It
    multiplies the radius range, and the centre density goes as ``1 / s^2``, so that every zone
    is filled at the same porosity.

    Attributes
    ----------
    fine_half_width : float
        Half width of the fine zone about x = 0 [m] (holds the notch tip, the ligament and the
        loading cap).
    transition : float
        Width of the band over which the scale rises from 1 to ``coarse_factor`` [m]; 0 gives a
        step.
    coarse_factor : float
        Size scale far from the ligament (>= 1; 1 is no grading at all).
    """

    fine_half_width: float
    transition: float
    coarse_factor: float

    def __post_init__(self):
        for name in ("fine_half_width", "transition", "coarse_factor"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ValueError(f"Grading: {name} must be a number, got {value!r}")
            if not np.isfinite(value):
                raise ValueError(f"Grading: {name} must be finite, got {value!r}")
        if self.fine_half_width < 0:
            raise ValueError(f"Grading: fine_half_width must be >= 0 m, got {self.fine_half_width}")
        if self.transition < 0:
            raise ValueError(f"Grading: transition must be >= 0 m, got {self.transition}")
        if self.coarse_factor < 1:
            raise ValueError(f"Grading: coarse_factor must be >= 1 (coarser away from the ligament), "
                             f"got {self.coarse_factor}")

    def scale(self, x: np.ndarray) -> np.ndarray:
        """Size scale s >= 1 at abscissae ``x`` [m] (any shape)."""
        distance = np.abs(np.asarray(x, dtype=float)) - self.fine_half_width
        if self.transition > 0:
            ramp = np.clip(distance / self.transition, 0.0, 1.0)
            rise = 0.5 * (1.0 - np.cos(np.pi * ramp))
        else:
            rise = (distance > 0).astype(float)
        return 1.0 + (self.coarse_factor - 1.0) * rise

    def count_factor(self, *, radius: float, n_samples: int = 20001) -> float:
        """Expected particle count in the semicircle of ``radius`` [m] relative to no grading.

        The area-weighted mean of ``1 / s^2`` over the semicircle (the centre density), by the
        midpoint rule over x.
        """
        x = (np.arange(n_samples) + 0.5) / n_samples * 2 * radius - radius
        height = np.sqrt(np.maximum(radius * radius - x * x, 0.0))
        return float(np.sum(height / self.scale(x) ** 2) / np.sum(height))

    def to_meta(self) -> dict:
        return {"fine_half_width_m": float(self.fine_half_width), "transition_m": float(self.transition),
                "coarse_factor": float(self.coarse_factor), "profile": "half-cosine in |x|"}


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

    def __init__(self, pos, radius, box, *, per_pair_cutoff: bool = False):
        self.pos = np.ascontiguousarray(pos, dtype=np.float64)
        self.radius = np.ascontiguousarray(radius, dtype=np.float64)
        self.box = np.asarray(box, dtype=np.float64)
        self.skin = 0.3
        # graded packings: with one global cutoff 2 R_max + skin, a fine disk would carry every
        # coarse-sized neighbourhood in its pair list; R_i + R_j + skin is as safe (the kernel
        # asks for a rebuild once a disk moved 0.45 skin) and keeps the list short
        self.per_pair_cutoff = per_pair_cutoff
        self._build()

    def _build(self):
        cutoff = 2 * self.radius.max() + self.skin
        pairs = cKDTree(self.pos).query_pairs(r=cutoff, output_type="ndarray").astype(np.int64)
        if self.per_pair_cutoff and pairs.size:
            d = self.pos[pairs[:, 1]] - self.pos[pairs[:, 0]]
            reach = self.radius[pairs[:, 0]] + self.radius[pairs[:, 1]] + self.skin
            pairs = pairs[np.einsum("ij,ij->i", d, d) < reach * reach]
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
    if relaxer.per_pair_cutoff:
        # graded: 1.3 (R_f + R_max) per floater, so a fine floater is not kept apart from
        # every other floater within two coarse diameters (still symmetric: a pair closer
        # than 1.3 (R_f + R_g) is seen from both sides)
        reach = 1.3 * (relaxer.radius[floaters] + float(relaxer.radius.max()))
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
                 max_steps: int = 200000, grading: Grading | None = None) -> Packing:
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
    grading : Grading, optional
        Coarser particles away from the ligament (see :class:`Grading`); None (default) gives
        the uniform packing, bitwise as without this option. The grading and zone diagnostics
        are recorded in ``meta["grading"]`` and ``meta["grading_diagnostics"]``.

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
    if grading is not None and not isinstance(grading, Grading):
        raise ValueError(f"make_packing: grading must be a Grading or None, got {type(grading).__name__}")
    if grading is not None and grading.coarse_factor * r_max > radius / 5:
        raise ValueError(f"make_packing: coarse radius {grading.coarse_factor} x r_max = "
                         f"{grading.coarse_factor * r_max} m is too large for radius {radius} m "
                         "(expected at least five coarse particles across the radius)")
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    box_area = 2 * radius * radius
    if grading is None:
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
    else:
        pos_fill, radii = _graded_fill(rng, grading, r_min=r_min, r_max=r_max, radius=radius,
                                       solid_area=(1 - porosity) * box_area)
        n = radii.size
        unit = float(radii.mean())
        box = (-radius / unit, radius / unit, 0.0, radius / unit)
        relaxer = _Relaxer(pos_fill / unit, radii / unit, box, per_pair_cutoff=True)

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
        relaxer = _Relaxer(relaxer.pos[~loose], relaxer.radius[~loose], relaxer.box,
                           per_pair_cutoff=relaxer.per_pair_cutoff)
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
    if grading is not None:
        meta["grading"] = grading.to_meta()
        meta["grading_diagnostics"] = _grading_diagnostics(grading, pos_m, rad_m, ci, cj, radius=radius,
                                                            notch_length=notch_length,
                                                            notch_width=notch_width)
    logger.info("genesis: %d particles, %d contacts, box porosity %.4f, stress %.3g Pa, %.1f s",
                rad_m.size, ci.size, box_porosity, sigma, t_pack)
    packing = Packing(pos_m, rad_m, ci, cj, geometry, meta)
    if out is not None:
        save_packing(out, packing)
    return packing


def _graded_fill(rng: np.random.Generator, grading: Grading, *, r_min: float, r_max: float,
                 radius: float, solid_area: float) -> tuple[np.ndarray, np.ndarray]:
    """Step 1 with grading: centres of density ~ 1/s^2, radii s(centre) x uniform[r_min, r_max].

    Centres are proposed uniformly in the box (x in [-R, R], y in [0, R]) and kept with
    probability 1/s^2 (rejection sampling); each proposal thus adds on average the ungraded mean
    disk area, whatever s, so every zone is filled at the same porosity. Disks are drawn until
    their area reaches ``solid_area`` [m^2]. A centre closer to a wall than its radius is moved
    inside, as in the ungraded fill. Returns positions (N, 2) and radii (N,) [m].
    """
    mean_area = np.pi * (r_min * r_min + r_min * r_max + r_max * r_max) / 3
    xs, ys, rs = [], [], []
    filled = 0.0
    while filled < solid_area:
        n_proposals = int((solid_area - filled) / mean_area * 1.05) + 16
        x = rng.uniform(-radius, radius, size=n_proposals)
        y = rng.uniform(0.0, radius, size=n_proposals)
        s = grading.scale(x)
        kept = rng.uniform(size=n_proposals) * s * s < 1.0
        r = s[kept] * rng.uniform(r_min, r_max, size=int(kept.sum()))
        xs.append(x[kept])
        ys.append(y[kept])
        rs.append(r)
        filled += float(np.sum(np.pi * r * r))
    x, y, radii = np.concatenate(xs), np.concatenate(ys), np.concatenate(rs)
    n = int(np.searchsorted(np.cumsum(np.pi * radii**2), solid_area)) + 1
    x, y, radii = x[:n], y[:n], radii[:n]
    pos = np.column_stack([np.clip(x, -radius + radii, radius - radii), np.clip(y, radii, radius - radii)])
    return pos, radii


def _grading_diagnostics(grading: Grading, pos: np.ndarray, rad: np.ndarray, ci: np.ndarray,
                         cj: np.ndarray, *, radius: float, notch_length: float, notch_width: float) -> dict:
    """Counts, mean radii and coordination of the fine and coarse zones of a carved packing.

    Coordination is taken over interior disks only (at least two of the zone's largest diameters
    away from the arc, the flat edge and the notch slot), so that the carved boundary does not
    dilute it.
    """
    ax = np.abs(pos[:, 0])
    fine = ax <= grading.fine_half_width
    coarse = ax >= grading.fine_half_width + grading.transition
    contacts = np.bincount(ci, minlength=rad.size) + np.bincount(cj, minlength=rad.size)

    def zone(mask):
        margin = 4 * float(rad[mask].max()) if mask.any() else 0.0  # two of the zone's largest diameters
        inner = mask & (np.hypot(pos[:, 0], pos[:, 1]) < radius - margin) & (pos[:, 1] > margin) \
            & ~((ax < notch_width / 2 + margin) & (pos[:, 1] < notch_length + margin))
        return {"n_particles": int(mask.sum()),
                "mean_radius_m": float(rad[mask].mean()) if mask.any() else None,
                "coordination_interior": float(contacts[inner].mean()) if inner.any() else None}

    return {"fine_zone": zone(fine), "coarse_zone": zone(coarse),
            "expected_count_factor": grading.count_factor(radius=radius)}


def _notch_area(length: float, width: float, tip_r: float) -> float:
    straight = width * (length - tip_r)
    flat_part = (width - 2 * tip_r) * tip_r
    return float(straight + flat_part + np.pi * tip_r**2 / 2)


def save_packing(path: str | Path, packing: Packing) -> None:
    """Write a packing as NPZ (``egbm.formats.packing``: "egbm-packing", version 1), atomically."""
    meta = dict(packing.meta)
    meta.setdefault("provenance", provenance(seed=meta.get("seed")))
    write_packing_npz(path, particle_pos=packing.pos, particle_radius=packing.radius,
                      contact_i=packing.contact_i, contact_j=packing.contact_j,
                      geometry=packing.geometry, meta=meta)


def load_packing(path: str | Path) -> Packing:
    """Read a packing written by :func:`save_packing`; refuse other files with a clear message."""
    data = read_packing_npz(path)
    return Packing(data["particle_pos"], data["particle_radius"], data["contact_i"],
                   data["contact_j"], data["geometry"], data["meta"])

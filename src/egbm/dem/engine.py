"""The DEM engine: state, neighbour search, boundaries, time step, energy and crack log.

:class:`Simulation` holds a model's state as flat arrays and advances it with the compiled
time loop of :mod:`egbm.dem.kernels`. Python is entered only between chunks of steps (to
record, check the stop rule, rebuild the neighbour list or write a checkpoint).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from egbm.dem import kernels as K
from egbm.dem.laws import BONDED, BROKEN_SHEAR, BROKEN_TENSION, NEVER_BONDED
from egbm.dem.model_file import MODEL_PBOND, MODEL_SJOINT, Model

logger = logging.getLogger(__name__)

#: largest accepted safety factor: the per-ball estimate sqrt(m/K) already sits inside the
#: stability limit 2/omega_max (contact-laws.md section 3), so 1.0 is the limit we accept
MAX_SAFETY = 1.0


class SimulationError(RuntimeError):
    """The state became non-finite or unphysical; the message names the step and particle."""


@dataclass
class Boundary:
    """A rigid wall (infinite line) or roller (disk) with a prescribed velocity.

    Parameters
    ----------
    name : str
        Label used in outputs (e.g. ``"load"``, ``"support_left"``).
    kind : {"wall", "roller"}
    point : (2,) tuple
        A point on the wall line, or the roller centre [m].
    normal : (2,) tuple
        Wall only: unit normal pointing towards the specimen side.
    radius : float
        Roller only: radius [m].
    velocity : (2,) tuple
        Prescribed velocity [m/s].
    emod : float
        Contact modulus E* [Pa]; the contact stiffness is k_n = 2 t E* (ball-wall
        deformability with L = R), k_s = k_n / kratio.
    kratio, mu : float
        k_n/k_s and friction of the boundary contacts.
    """

    name: str
    kind: str
    point: tuple
    normal: tuple = (0.0, 1.0)
    radius: float = 0.0
    velocity: tuple = (0.0, 0.0)
    emod: float = 64e9
    kratio: float = 1.0
    mu: float = 0.0

    def row(self, thickness: float) -> np.ndarray:
        if self.kind not in ("wall", "roller"):
            raise ValueError(f"boundary {self.name!r}: kind must be 'wall' or 'roller', "
                             f"got {self.kind!r}")
        if not (self.emod > 0 and self.kratio > 0 and self.mu >= 0):
            raise ValueError(f"boundary {self.name!r}: emod and kratio must be > 0, mu >= 0")
        row = np.zeros(K.N_BPAR)
        row[K.BP_X], row[K.BP_Y] = self.point
        if self.kind == "wall":
            nrm = np.asarray(self.normal, float)
            nrm = nrm / np.linalg.norm(nrm)
            row[K.BP_TYPE] = K.WALL
            row[K.BP_A], row[K.BP_B] = nrm
        else:
            if not self.radius > 0:
                raise ValueError(f"roller {self.name!r}: radius must be > 0, got {self.radius}")
            row[K.BP_TYPE] = K.ROLLER
            row[K.BP_A] = self.radius
        row[K.BP_VX], row[K.BP_VY] = self.velocity
        row[K.BP_KN] = 2.0 * thickness * self.emod
        row[K.BP_KS] = row[K.BP_KN] / self.kratio
        row[K.BP_MU] = self.mu
        return row


def Wall(name, point, normal, velocity=(0.0, 0.0), *, emod=64e9, kratio=1.0, mu=0.0):
    """A rigid line wall; ``normal`` points into the specimen side. See :class:`Boundary`."""
    return Boundary(name, "wall", tuple(point), normal=tuple(normal), velocity=tuple(velocity),
                    emod=emod, kratio=kratio, mu=mu)


def Roller(name, centre, radius, velocity=(0.0, 0.0), *, emod=64e9, kratio=1.0, mu=0.0):
    """A rigid, non-rotating disk roller of ``radius`` [m]. See :class:`Boundary`."""
    return Boundary(name, "roller", tuple(centre), radius=float(radius),
                    velocity=tuple(velocity), emod=emod, kratio=kratio, mu=mu)


_STATE_FIELDS = ("pos", "vel", "rot", "omg", "vel_prev", "omg_prev", "pos0", "cstate_p",
                 "chist_p", "brk_step_p", "brk_p", "d_ci", "d_cj", "d_chist", "bpar", "bc_p",
                 "bc_b", "bc_fs", "bc_fn", "bwork", "bfric", "bdisp", "damp_work", "fixed_work",
                 "fric_dyn")


class Simulation:
    """A bonded-disk DEM simulation of one model.

    Parameters
    ----------
    model : Model
        Validated model (:func:`egbm.dem.model_file.load_model`).
    boundaries : sequence of Boundary
        Walls and rollers; their order fixes their index in reaction arrays.
    damping : float
        Local damping coefficient alpha in [0, 1) (0.7 for bonded rock).
    dt_safety : float
        Fraction of the critical time step, in (0, 1]; larger values are refused.
    density_scale : float
        Uniform mass scaling factor f (masses and inertias x f; dt grows by sqrt(f)).
    skin : float, optional
        Verlet skin [m]; default 0.2 x the smallest radius.
    fixed : (N,) bool array, optional
        Particles whose velocity and spin are prescribed (kept at their initial values).
    velocity : (N, 2) array, optional
        Initial velocities [m/s] (default zero); ``spin`` (N,) initial spins [rad/s].
    overlap_limit : float
        A non-bonded overlap above this fraction of the smaller radius is an error.
    speed_limit : float
        A particle travelling more than this fraction of its radius in one step is an error.
    parallel : bool, optional
        Force the threaded (True) or serial (False) kernels; default: threaded when numba has
        more than one thread and N >= 4000. Both give bitwise the same results.
    """

    def __init__(self, model: Model, boundaries=(), *, damping=0.7, dt_safety=0.4,
                 density_scale=1.0, skin=None, fixed=None, velocity=None, spin=None,
                 overlap_limit=0.5, speed_limit=0.05, parallel=None):
        if not 0.0 <= damping < 1.0:
            raise ValueError(f"damping must lie in [0, 1), got {damping}")
        if not (0.0 < dt_safety <= MAX_SAFETY):
            raise ValueError(f"dt_safety {dt_safety} is outside (0, {MAX_SAFETY}]: a safety "
                             "factor above 1 exceeds the stable time step")
        if not density_scale > 0:
            raise ValueError(f"density_scale must be > 0, got {density_scale}")
        self.model = model
        self.boundaries = list(boundaries)
        names = [b.name for b in self.boundaries]
        if len(set(names)) != len(names):
            raise ValueError(f"boundary names must be unique, got {names}")
        self.damping = float(damping)
        self.dt_safety = float(dt_safety)
        self.density_scale = float(density_scale)
        self.thickness = float(model.thickness)
        n = model.n_particles
        self.n = n
        emod0 = model.mineral_emod[0]
        if np.any(model.particle_mineral == 0) and not emod0 > 0:
            raise ValueError(f"{model.source}: particles with mineral 0 need mineral_emod[0] > 0 "
                             "for the contacts they may form")
        self.radius = model.particle_radius.copy()
        self.mass = (model.particle_density * math.pi * self.radius**2 * self.thickness
                     * self.density_scale)
        self.inertia = 0.5 * self.mass * self.radius**2
        self.pos = model.particle_pos.copy()
        self.vel = np.zeros((n, 2)) if velocity is None else np.array(velocity, float)
        self.omg = np.zeros(n) if spin is None else np.array(spin, float)
        self.rot = np.zeros(n)
        self.vel_prev = self.vel.copy()
        self.omg_prev = self.omg.copy()
        self.fixed = np.zeros(n, np.bool_) if fixed is None else np.asarray(fixed, np.bool_)
        self.skin = float(skin) if skin is not None else 0.2 * float(self.radius.min())
        self.overlap_limit = float(overlap_limit)
        self.speed_frac = float(speed_limit)
        self._setup_persistent_contacts()
        self.bpar = (np.array([b.row(self.thickness) for b in self.boundaries])
                     if self.boundaries else np.zeros((0, K.N_BPAR)))
        nb = len(self.boundaries)
        self.bwork = np.zeros(nb)
        self.bfric = np.zeros(nb)
        self.bdisp = np.zeros(nb)
        self.breact = np.zeros((nb, 2))
        self.damp_work = np.zeros(n)
        self.fixed_work = np.zeros(n)
        self.fric_dyn = 0.0  # friction work of dynamic contacts already dropped
        self.force = np.zeros((n, 2))
        self.moment = np.zeros(n)
        self.d_ci = np.zeros(0, np.int32)
        self.d_cj = np.zeros(0, np.int32)
        self.d_chist = np.zeros((K.N_CHIST, 0))
        self.bc_p = np.zeros(0, np.int32)
        self.bc_b = np.zeros(0, np.int32)
        self.bc_fs = np.zeros(0)
        self.bc_fn = np.zeros(0)
        self.step = 0
        self.time = 0.0
        self.rebuilds = 0
        self.dt = None
        self.fresh = True
        self.parallel = parallel
        self._pending = None
        self._no_pending = (np.zeros(0, np.bool_), np.zeros((0, 2)), np.zeros(0))
        self.rebuild()
        self.dt_critical = self.critical_dt()
        self.dt = self.dt_safety * self.dt_critical

    # ------------------------------------------------------------------ set-up
    def _setup_persistent_contacts(self):
        m = self.model
        n = self.n
        keys = m.contact_i.astype(np.int64) * n + m.contact_j
        self.p_order = np.argsort(keys, kind="mergesort")
        o = self.p_order
        self.p_keys = keys[o]
        self.p_ci = m.contact_i[o].astype(np.int32)
        self.p_cj = m.contact_j[o].astype(np.int32)
        self.p_model = m.contact_model[o].astype(np.int8)
        nc = o.size
        self.n_persistent = nc
        cpar = np.zeros((K.N_CPAR, nc))
        cpar[K.P_KN] = m.contact_kn[o]
        cpar[K.P_KS] = m.contact_ks[o]
        cpar[K.P_MU] = m.contact_mu[o]
        cpar[K.P_PKN] = m.pb_kn[o]
        cpar[K.P_PKS] = m.pb_ks[o]
        cpar[K.P_PR] = m.pb_radius[o]
        cpar[K.P_PTEN] = m.pb_ten[o]
        cpar[K.P_PCOH] = m.pb_coh[o]
        cpar[K.P_PTAN] = np.tan(np.radians(m.pb_fa_deg[o]))
        cpar[K.P_PMCF] = m.pb_mcf[o]
        cpar[K.P_SKN] = m.sj_kn[o]
        cpar[K.P_SKS] = m.sj_ks[o]
        cpar[K.P_SR] = m.sj_radius[o]
        cpar[K.P_STEN] = m.sj_ten[o]
        cpar[K.P_SCOH] = m.sj_coh[o]
        cpar[K.P_STAN] = np.tan(np.radians(m.sj_fa_deg[o]))
        cpar[K.P_SMU] = m.sj_mu[o]
        cpar[K.P_SNX] = m.sj_normal[o, 0]
        cpar[K.P_SNY] = m.sj_normal[o, 1]
        self.cpar_p = cpar
        bonded = (self.p_model == MODEL_PBOND) | (self.p_model == MODEL_SJOINT)
        self.cstate_p = np.where(bonded, BONDED, NEVER_BONDED).astype(np.int8)
        self.chist_p = np.zeros((K.N_CHIST, nc))
        self.brk_step_p = np.full(nc, -1, np.int64)
        self.brk_p = np.zeros((K.N_BRK, nc))

    def _new_contact_params(self, ci, cj):
        m = self.model
        ma = m.particle_mineral[ci]
        mb = m.particle_mineral[cj]
        emod = 0.5 * (m.mineral_emod[ma] + m.mineral_emod[mb])
        kratio = 0.5 * (m.mineral_kratio[ma] + m.mineral_kratio[mb])
        mu = 0.5 * (m.mineral_mu[ma] + m.mineral_mu[mb])
        ri, rj = self.radius[ci], self.radius[cj]
        cpar = np.zeros((K.N_CPAR, ci.size))
        cpar[K.P_KN] = 2.0 * np.minimum(ri, rj) * self.thickness * emod / (ri + rj)
        cpar[K.P_KS] = cpar[K.P_KN] / kratio
        cpar[K.P_MU] = mu
        return cpar

    def rebuild(self):
        """Neighbour search (cell list + Verlet skin); carries contact histories over."""
        if not np.all(np.isfinite(self.pos)):
            bad = int(np.flatnonzero(~np.isfinite(self.pos).all(1))[0])
            raise SimulationError(f"step {self.step}: particle {bad} has a non-finite position")
        cell = 2.0 * float(self.radius.max()) + self.skin
        pi, pj = K.cell_pairs(self.pos, self.radius, self.skin, cell)
        keys = pi.astype(np.int64) * self.n + pj
        if self.n_persistent:
            loc = np.searchsorted(self.p_keys, keys)
            loc = np.minimum(loc, self.n_persistent - 1)
            keep = self.p_keys[loc] != keys
        else:
            keep = np.ones(keys.size, bool)
        pi, pj, keys = pi[keep], pj[keep], keys[keep]
        new_hist = np.zeros((K.N_CHIST, keys.size))
        if self.d_ci.size:
            old_keys = self.d_ci.astype(np.int64) * self.n + self.d_cj
            loc = np.searchsorted(old_keys, keys)
            loc = np.minimum(loc, old_keys.size - 1)
            hit = old_keys[loc] == keys
            new_hist[:, hit] = self.d_chist[:, loc[hit]]
            gone = np.ones(old_keys.size, bool)
            gone[loc[hit]] = False
            self.fric_dyn += float(self.d_chist[K.H_FRIC, gone].sum())
        self.d_ci, self.d_cj, self.d_chist = pi, pj, new_hist
        self._d_cpar = self._new_contact_params(pi, pj)
        self._assemble()
        self._boundary_contacts()
        self.pos0 = self.pos.copy()
        self.bdisp[:] = 0.0
        self.rebuilds += 1
        if self.dt is not None:
            crit = self.critical_dt()
            if self.dt_safety * crit < self.dt:
                logger.info("step %d: new contacts lower the critical time step to %.4g s",
                            self.step, crit)
                self.dt = self.dt_safety * crit
                self.dt_critical = crit

    def _assemble(self):
        """Concatenate persistent and dynamic contacts into the arrays the kernels use."""
        nd = self.d_ci.size
        self.ci = np.concatenate([self.p_ci, self.d_ci]).astype(np.int32)
        self.cj = np.concatenate([self.p_cj, self.d_cj]).astype(np.int32)
        self.cmodel = np.concatenate([self.p_model, np.zeros(nd, np.int8)])
        self.cstate = np.concatenate([self.cstate_p, np.zeros(nd, np.int8)])
        self.cpar = np.ascontiguousarray(np.concatenate([self.cpar_p, self._d_cpar], axis=1))
        self.chist = np.ascontiguousarray(np.concatenate([self.chist_p, self.d_chist], axis=1))
        self.brk_step = np.concatenate([self.brk_step_p, np.full(nd, -1, np.int64)])
        self.brk = np.ascontiguousarray(np.concatenate([self.brk_p, np.zeros((K.N_BRK, nd))],
                                                       axis=1))
        self.cout = np.zeros((K.N_COUT, self.ci.size))
        self.adj_ptr, self.adj_idx = K.build_adjacency(self.n, self.ci, self.cj)

    def _split(self):
        """Copy the kernel arrays back into their persistent/dynamic parts."""
        npers = self.n_persistent
        self.cstate_p = self.cstate[:npers].copy()
        self.chist_p = self.chist[:, :npers].copy()
        self.brk_step_p = self.brk_step[:npers].copy()
        self.brk_p = self.brk[:, :npers].copy()
        self.d_chist = self.chist[:, npers:].copy()

    def _boundary_contacts(self):
        nb = len(self.boundaries)
        old = {}
        for k in range(self.bc_p.size):
            old[(int(self.bc_p[k]), int(self.bc_b[k]))] = (self.bc_fs[k], self.bc_fn[k])
        ps, bs = [], []
        for b in range(nb):
            row = self.bpar[b]
            if row[K.BP_TYPE] == K.WALL:
                gap = ((self.pos[:, 0] - row[K.BP_X]) * row[K.BP_A]
                       + (self.pos[:, 1] - row[K.BP_Y]) * row[K.BP_B] - self.radius)
            else:
                gap = (np.hypot(self.pos[:, 0] - row[K.BP_X], self.pos[:, 1] - row[K.BP_Y])
                       - self.radius - row[K.BP_A])
            near = np.flatnonzero(gap < self.skin)
            ps.append(near)
            bs.append(np.full(near.size, b))
        self.bc_p = (np.concatenate(ps) if ps else np.zeros(0)).astype(np.int32)
        self.bc_b = (np.concatenate(bs) if bs else np.zeros(0)).astype(np.int32)
        self.bc_fs = np.array([old.get((int(p), int(b)), (0.0, 0.0))[0]
                               for p, b in zip(self.bc_p, self.bc_b)], float)
        self.bc_fn = np.array([old.get((int(p), int(b)), (0.0, 0.0))[1]
                               for p, b in zip(self.bc_p, self.bc_b)], float)

    # ------------------------------------------------------------------ time step
    def particle_timesteps(self) -> np.ndarray:
        """Per-particle stable step min(sqrt(m/K_t), sqrt(I/K_r)) [s] (inf if unconnected)."""
        kt, kr = K.particle_stiffness(self.n, self.radius, self.ci, self.cj, self.cmodel,
                                      self.cstate, self.cpar, self.thickness, self.bc_p,
                                      self.bc_b, self.bpar)
        with np.errstate(divide="ignore"):
            dtt = np.sqrt(self.mass / kt)
            dtr = np.sqrt(self.inertia / kr)
        return np.minimum(dtt, dtr)

    def critical_dt(self) -> float:
        """The critical time step min_i dt_i [s] from actual masses and stiffnesses."""
        dts = self.particle_timesteps()
        dts = dts[~self.fixed] if np.any(~self.fixed) else dts
        crit = float(dts.min()) if dts.size else math.inf
        if not math.isfinite(crit):
            crit = float(np.min(np.sqrt(self.mass / (2 * self.cpar[K.P_KN].max()))
                                if self.cpar.shape[1] else self.radius))
        return crit

    def set_dt(self, dt: float, *, unsafe: bool = False) -> None:
        """Set the time step [s] directly; above the critical step only with ``unsafe=True``
        (for stability tests)."""
        if dt > self.dt_critical * MAX_SAFETY and not unsafe:
            raise ValueError(f"dt {dt:.4g} s exceeds the critical time step "
                             f"{self.dt_critical:.4g} s")
        self.dt = float(dt)

    # ------------------------------------------------------------------ time loop
    def run(self, nsteps: int) -> np.ndarray:
        """Advance ``nsteps`` steps. Returns the boundary reactions of every step, (nsteps, B, 2)
        [N] (force each boundary exerts on the specimen)."""
        nb = len(self.boundaries)
        log = np.zeros((nsteps, nb, 2))
        done = 0
        r = self.radius
        speed_limit = self.speed_frac * r / self.dt
        spin_limit = self.speed_frac / self.dt * np.ones(self.n)
        while done < nsteps:
            code, ndone, index = K.run_steps(
                nsteps - done, self.step, self.dt, self.damping, self.thickness, self.pos,
                self.vel, self.rot, self.omg, self.radius, self.mass, self.inertia, self.fixed,
                self.ci, self.cj, self.cmodel, self.cstate, self.cpar, self.chist, self.cout,
                self.brk_step, self.brk, self.adj_ptr, self.adj_idx, self.bpar, self.bc_p,
                self.bc_b, self.bc_fs, self.bc_fn, self.breact, self.bfric, self.bwork,
                self.bdisp, self.force, self.moment, self.pos0, 0.5 * self.skin,
                self.damp_work, self.fixed_work, speed_limit, spin_limit, self.overlap_limit,
                log[done:], self.vel_prev, self.omg_prev, self.fresh and done == 0,
                *self._pending_velocity(), self._use_parallel())
            self.fresh = False
            self._pending = None
            self.step += ndone
            self.time += ndone * self.dt
            done += ndone
            if code == K.BAD_PARTICLE:
                self._split()
                p = int(index)
                raise SimulationError(
                    f"step {self.step}: particle {p} at ({self.pos[p, 0]:.6g}, "
                    f"{self.pos[p, 1]:.6g}) m has velocity ({self.vel[p, 0]:.4g}, "
                    f"{self.vel[p, 1]:.4g}) m/s, spin {self.omg[p]:.4g} rad/s: non-finite or "
                    f"more than {self.speed_frac:g} radius per step (dt = {self.dt:.4g} s); "
                    "the time step is probably too large")
            if code == K.BAD_OVERLAP:
                self._split()
                c = int(index)
                i, j = int(self.ci[c]), int(self.cj[c])
                dist = float(np.hypot(*(self.pos[j] - self.pos[i])))
                raise SimulationError(
                    f"step {self.step}: particles {i} and {j} overlap by "
                    f"{self.radius[i] + self.radius[j] - dist:.4g} m, more than "
                    f"{self.overlap_limit:g} x the smaller radius")
            if code == K.NEEDS_REBUILD:
                self._split()
                self.rebuild()
                speed_limit = self.speed_frac * r / self.dt
                spin_limit = self.speed_frac / self.dt * np.ones(self.n)
        self._split()
        return log

    # ------------------------------------------------------------------ diagnostics
    def broken_count(self) -> int:
        """Number of bonds and joints broken so far."""
        return int(np.count_nonzero((self.cstate_p == BROKEN_TENSION)
                                    | (self.cstate_p == BROKEN_SHEAR)))

    def breaks_since(self, step_from: int) -> np.ndarray:
        """Indices (in the sorted persistent order) of contacts broken at step >= step_from."""
        return np.flatnonzero(self.brk_step_p >= step_from)

    def crack_rows(self, idx: np.ndarray, load_of_step=None) -> list[dict]:
        """Crack-log rows (docs/run-format.md cracks.csv) of persistent contacts ``idx``."""
        m = self.model
        rows = []
        for c in idx:
            i, j = int(self.p_ci[c]), int(self.p_cj[c])
            model = int(self.p_model[c])
            rb = self.cpar_p[K.P_PR if model == MODEL_PBOND else K.P_SR, c]
            step = int(self.brk_step_p[c])
            rows.append({
                "step": step, "time_s": None,
                "x_m": self.brk_p[K.B_X, c], "y_m": self.brk_p[K.B_Y, c],
                "nx": self.brk_p[K.B_NX, c], "ny": self.brk_p[K.B_NY, c], "size_m": 2.0 * rb,
                "kind": "intragranular" if model == MODEL_PBOND else "intergranular",
                "mode": "tensile" if self.cstate_p[c] == BROKEN_TENSION else "shear",
                "particle_i": i, "particle_j": j,
                "mineral_i": int(m.particle_mineral[i]), "mineral_j": int(m.particle_mineral[j]),
                "grain_i": int(m.particle_grain[i]), "grain_j": int(m.particle_grain[j]),
                "dfn_weakened": bool(m.dfn_weakened[self.p_order[c]]),
                "load_N": None if load_of_step is None else float(load_of_step(step)),
                "energy_J": self.brk_p[K.B_ENERGY, c],
            })
        return rows

    def energies(self) -> dict:
        """Energy bookkeeping at the last completed step [J].

        kinetic (velocities averaged to the integer step), strain (stored in contacts, bonds,
        joints and boundary contacts), friction and damping (dissipated, positive),
        bond_break (strain energy of bonds at the moment they broke), boundary_work (work done
        on the specimen by walls, rollers and fixed particles).
        """
        free = ~self.fixed
        vmid = 0.5 * (self.vel + self.vel_prev)
        wmid = 0.5 * (self.omg + self.omg_prev)
        kinetic = 0.5 * float(np.sum(self.mass[free] * (vmid[free] ** 2).sum(1))
                              + np.sum(self.inertia[free] * wmid[free] ** 2))
        h, p, md = self.chist, self.cpar, self.cmodel
        t = self.thickness
        with np.errstate(divide="ignore", invalid="ignore"):
            lin = md != K.SJOINT
            e_lin = np.where(lin, 0.5 * h[K.H_FNL] ** 2 / p[K.P_KN] + 0.5 * h[K.H_FS] ** 2
                             / p[K.P_KS], 0.0)
            pb = (md == K.PBOND) & (self.cstate == BONDED)
            area = 2 * p[K.P_PR] * t
            inert = (2.0 / 3.0) * p[K.P_PR] ** 3 * t
            e_pb = np.where(pb, 0.5 * h[K.H_PFN] ** 2 / (p[K.P_PKN] * area)
                            + 0.5 * h[K.H_PFS] ** 2 / (p[K.P_PKS] * area)
                            + 0.5 * h[K.H_PM] ** 2 / (p[K.P_PKN] * inert), 0.0)
            sj = md == K.SJOINT
            sarea = 2 * p[K.P_SR] * t
            e_sj = np.where(sj, 0.5 * h[K.H_SFN] ** 2 / (p[K.P_SKN] * sarea)
                            + 0.5 * h[K.H_SFS] ** 2 / (p[K.P_SKS] * sarea), 0.0)
        e_bc = 0.0
        if self.bc_p.size:
            kn = self.bpar[self.bc_b, K.BP_KN]
            ks = self.bpar[self.bc_b, K.BP_KS]
            e_bc = float(np.sum(0.5 * self.bc_fn ** 2 / kn + 0.5 * self.bc_fs ** 2 / ks))
        strain = float(e_lin.sum() + e_pb.sum() + e_sj.sum()) + e_bc
        friction = float(h[K.H_FRIC].sum()) + self.fric_dyn + float(self.bfric.sum())
        damping = -float(self.damp_work.sum())
        broken = self.brk_step_p >= 0
        bond_break = float(self.brk_p[K.B_ENERGY, broken].sum())
        boundary = float(self.bwork.sum()) - float(self.fixed_work.sum())
        return {"kinetic": kinetic, "strain": strain, "friction": friction, "damping": damping,
                "bond_break": bond_break, "boundary_work": boundary}

    def set_particle_velocity(self, index, velocity=None, spin=None) -> None:
        """Set velocities [m/s] and/or spins [rad/s] of particles ``index`` for the coming steps
        (for fixed particles: their prescribed motion)."""
        if self._pending is None:
            self._pending = (np.zeros(self.n, np.bool_), self.vel.copy(), self.omg.copy())
        mask, vel, omg = self._pending
        mask[index] = True
        if velocity is not None:
            vel[index] = velocity
        if spin is not None:
            omg[index] = spin

    def _use_parallel(self) -> bool:
        """Threads only pay off on large systems; both paths give the same bits."""
        import numba

        if self.parallel is not None:
            return bool(self.parallel)
        return numba.get_num_threads() > 1 and self.n >= 4000

    def _pending_velocity(self):
        if self._pending is None:
            return self._no_pending
        return self._pending

    def boundary_index(self, name: str) -> int:
        for k, b in enumerate(self.boundaries):
            if b.name == name:
                return k
        raise KeyError(f"no boundary named {name!r}; have {[b.name for b in self.boundaries]}")

    def boundary_position(self, name: str) -> np.ndarray:
        """Current reference point of a boundary [m]."""
        k = self.boundary_index(name)
        return self.bpar[k, [K.BP_X, K.BP_Y]].copy()

    def set_boundary_velocity(self, name: str, velocity) -> None:
        """Change a boundary's prescribed velocity [m/s]."""
        k = self.boundary_index(name)
        self.bpar[k, K.BP_VX], self.bpar[k, K.BP_VY] = velocity

    def contact_state_model_order(self) -> np.ndarray:
        """``pb_state``/``sj_state`` per model contact, in the model file's order."""
        out = np.empty(self.n_persistent, np.int8)
        out[self.p_order] = self.cstate_p
        return out

    # ------------------------------------------------------------------ checkpoint
    def get_state(self) -> dict:
        """All mutable state as a dict of arrays (for checkpoints)."""
        st = {k: np.asarray(getattr(self, k)).copy() for k in _STATE_FIELDS}
        st["scalars"] = np.array([self.step, self.time, self.dt, self.dt_critical,
                                  self.rebuilds], float)
        st["step_int"] = np.array(self.step, np.int64)
        return st

    def set_state(self, st: dict) -> None:
        """Restore a state saved by :meth:`get_state` (same model and boundaries)."""
        for k in _STATE_FIELDS:
            val = np.asarray(st[k])
            setattr(self, k, val.copy() if val.ndim else float(val))
        self.step = int(st["step_int"])
        _, self.time, self.dt, self.dt_critical, rebuilds = (float(x) for x in st["scalars"])
        self.rebuilds = int(rebuilds)
        self._d_cpar = self._new_contact_params(self.d_ci, self.d_cj)
        self.fresh = False
        self._pending = None
        self._assemble()

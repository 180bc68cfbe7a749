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
from egbm.dem import laws as law_registry
from egbm.dem.laws import BONDED, BROKEN_SHEAR, BROKEN_TENSION, NEVER_BONDED
from egbm.dem.laws.linear import linear_energy
from egbm.dem.model_file import Model

logger = logging.getLogger(__name__)

#: from this many contacts on, the prange-compiled kernels are used even on one thread
PRANGE_MIN_CONTACTS = 3000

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


#: checkpoint keys -> Simulation attributes (arrays in the engine's internal order)
_STATE_FIELDS = {
    "pos": "_pos", "vel": "_vel", "rot": "_rot", "omg": "_omg", "vel_prev": "_vel_prev",
    "omg_prev": "_omg_prev", "pos0": "_pos0", "cstate_p": "cstate_p", "kh_p": "kh_p",
    "brk_step_p": "brk_step_p", "brk_p": "_brk_p", "d_ci": "d_ci", "d_cj": "d_cj",
    "d_kh": "d_kh", "bpar": "bpar", "bc_p": "bc_p", "bc_b": "bc_b", "bc_fs": "bc_fs",
    "bc_fn": "bc_fn", "bwork": "bwork", "bfric": "bfric", "bdisp": "bdisp",
    "damp_work": "damp_work", "fixed_work": "fixed_work", "fric_dyn": "fric_dyn",
    "vel_ref": "_vel_ref", "omg_ref": "_omg_ref",
}
STATE_VERSION = 4  # 4: break records carry the bond moment (brk_p has 8 columns)

# rows of ``Simulation.brk_p``
B_X, B_Y, B_NX, B_NY, B_ENERGY, B_FN, B_FS, B_M = range(8)


def _model_order(internal: np.ndarray, inv: np.ndarray) -> np.ndarray:
    return internal[inv]


class Simulation:
    """A bonded-disk DEM simulation of one model.

    Particle arrays exposed as attributes (``pos``, ``vel``, ``rot``, ``omg``, ``force``,
    ``moment``, ``radius``, ``mass``, ``inertia``, ``fixed``) and all particle indices in
    arguments and outputs are in the model's order; internally the particles are stored in a
    Morton order of their initial positions (``reorder``) so that contacts touch nearby
    memory. The attributes are copies: change the state through the methods.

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
        Force the threaded (True) or single-thread (False) path; default: threaded when numba
        has more than one thread and N >= 4000. Both give bitwise the same results.
    mass_scaling_quantile : float, optional
        Per-particle density scaling (off by default): particles whose stable step is below
        this quantile of all particles' steps get the mass that lifts them to it (see
        :meth:`_scale_masses`).
    reorder : bool
        Store particles in Morton order internally (default True; results differ from the
        model order only by the summation order of the contact forces).
    """

    def __init__(self, model: Model, boundaries=(), *, damping=0.7, dt_safety=0.4,
                 density_scale=1.0, skin=None, fixed=None, velocity=None, spin=None,
                 overlap_limit=0.5, speed_limit=0.05, parallel=None, reorder=True,
                 mass_scaling_quantile=None):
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
        if reorder and n > 1:
            keys = K.morton_keys(model.particle_pos, 2.0 * float(model.particle_radius.mean()))
            self._perm = np.argsort(keys, kind="stable")
        else:
            self._perm = np.arange(n)
        self._inv = np.empty(n, np.int64)
        self._inv[self._perm] = np.arange(n)
        perm = self._perm
        self._radius = model.particle_radius[perm].copy()
        self._mass = (model.particle_density[perm] * math.pi * self._radius**2 * self.thickness
                      * self.density_scale)
        self._inertia = 0.5 * self._mass * self._radius**2
        self._inv_mass = 1.0 / self._mass
        self._inv_inertia = 1.0 / self._inertia
        self._mineral = model.particle_mineral[perm]
        self._pos = model.particle_pos[perm].copy()
        self._vel = (np.zeros((n, 2)) if velocity is None
                     else np.array(np.broadcast_to(np.asarray(velocity, float), (n, 2))[perm]))
        self._omg = (np.zeros(n) if spin is None
                     else np.array(np.broadcast_to(np.asarray(spin, float), (n,))[perm]))
        self._rot = np.zeros(n)
        self._vel_prev = self._vel.copy()
        self._omg_prev = self._omg.copy()
        # running mean velocities for relative local damping (zero: classic local damping)
        self._vel_ref = np.zeros((n, 2))
        self._omg_ref = np.zeros(n)
        self.damping_memory = 0.0
        self._fixed = (np.zeros(n, np.bool_) if fixed is None
                       else np.asarray(fixed, np.bool_)[perm].copy())
        self.skin = float(skin) if skin is not None else 0.2 * float(self._radius.min())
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
        self._force = np.zeros((n, 2))
        self._moment = np.zeros(n)
        self.d_ci = np.zeros(0, np.int32)
        self.d_cj = np.zeros(0, np.int32)
        self.d_kh = np.zeros((0, self.kh_p.shape[1]))
        self.bc_p = np.zeros(0, np.int32)
        self.bc_b = np.zeros(0, np.int32)
        self.bc_fs = np.zeros(0)
        self.bc_fn = np.zeros(0)
        self.step = 0
        self._time_base = 0.0  # time and step of the last change of dt: the time is
        self._step_base = 0  # recomputed from them, so it does not depend on chunking
        self.rebuilds = 0
        self._dt = None
        self.fresh = True
        self.parallel = parallel
        self._pending = None
        self._no_pending = (np.zeros(0, np.bool_), np.zeros((0, 2)), np.zeros(0))
        self.rebuild()
        self.added_mass_fraction = 0.0
        if mass_scaling_quantile is not None:
            self._scale_masses(float(mass_scaling_quantile))
        self.dt_critical = self.critical_dt()
        self.dt = self.dt_safety * self.dt_critical

    @property
    def dt(self):
        """The time step [s]."""
        return self._dt

    @dt.setter
    def dt(self, value):
        if self._dt is not None:
            self._time_base = self.time
            self._step_base = self.step
        self._dt = None if value is None else float(value)

    @property
    def time(self) -> float:
        """Simulated time at the current step [s]."""
        if self._dt is None:
            return self._time_base
        return self._time_base + (self.step - self._step_base) * self._dt

    # ------------------------------------------------------------------ model-order views
    pos = property(lambda self: _model_order(self._pos, self._inv),
                   doc="(N, 2) positions x^n [m], model order (a copy).")
    vel = property(lambda self: _model_order(self._vel, self._inv),
                   doc="(N, 2) velocities v^(n-1/2) [m/s], model order (a copy).")
    rot = property(lambda self: _model_order(self._rot, self._inv),
                   doc="(N,) accumulated rotations [rad], model order (a copy).")
    omg = property(lambda self: _model_order(self._omg, self._inv),
                   doc="(N,) spins [rad/s], model order (a copy).")
    vel_prev = property(lambda self: _model_order(self._vel_prev, self._inv))
    omg_prev = property(lambda self: _model_order(self._omg_prev, self._inv))
    force = property(lambda self: _model_order(self._force, self._inv),
                     doc="(N, 2) total force of the last step [N], model order (a copy).")
    moment = property(lambda self: _model_order(self._moment, self._inv),
                      doc="(N,) total moment of the last step [N m], model order (a copy).")
    radius = property(lambda self: _model_order(self._radius, self._inv))
    mass = property(lambda self: _model_order(self._mass, self._inv))
    inertia = property(lambda self: _model_order(self._inertia, self._inv))
    fixed = property(lambda self: _model_order(self._fixed, self._inv))

    @property
    def ci(self) -> np.ndarray:
        """(C,) first particle (model id) of every contact the kernels evaluate."""
        return self._perm[self._ci]

    @property
    def cj(self) -> np.ndarray:
        """(C,) second particle (model id); ``cout`` gives the force on it."""
        return self._perm[self._cj]

    @property
    def cout(self) -> np.ndarray:
        """(4, C) force on j (x, y) [N] and moments on i and j [N m] of the last step."""
        return self._cout.T

    @property
    def p_ci(self) -> np.ndarray:
        """(P,) model ids of the first particle of each persistent (model-file) contact."""
        return self.model.contact_i[self.p_order]

    @property
    def p_cj(self) -> np.ndarray:
        return self.model.contact_j[self.p_order]

    @property
    def brk_p(self) -> np.ndarray:
        """(7, P) break record of the persistent contacts (rows ``B_*``)."""
        return self._brk_p.T

    # ------------------------------------------------------------------ set-up
    def _setup_persistent_contacts(self):
        m = self.model
        n = self.n
        ci = self._inv[m.contact_i]
        cj = self._inv[m.contact_j]
        lo = np.minimum(ci, cj)
        hi = np.maximum(ci, cj)
        # contacts grouped by law in the registry's order (egbm.dem.laws)
        self.laws = tuple(law_registry.REGISTRY)
        if self.laws[-1].name != "linear":
            raise RuntimeError("the linear law must be the registry's last (it takes the "
                               "neighbour search's contacts)")
        self._kernels = K.kernels_for(self.laws)
        rank = np.full(256, -1, np.int64)
        for k, law in enumerate(self.laws):
            rank[law.code] = k
        group = rank[m.contact_model.astype(np.int64)]
        if np.any(group < 0):
            bad = int(m.contact_model[np.flatnonzero(group < 0)[0]])
            raise ValueError(f"{m.source}: contact_model {bad} is not a registered law "
                             f"({law_registry.codes()})")
        self.p_order = np.lexsort((hi, lo, group))
        o = self.p_order
        self._p_ci = ci[o].astype(np.int32)
        self._p_cj = cj[o].astype(np.int32)
        self.p_model = m.contact_model[o].astype(np.int8)
        keys = (lo * n + hi)[o]
        self._p_key_order = np.argsort(keys, kind="stable")
        self._p_keys_sorted = keys[self._p_key_order]
        nc = o.size
        self.n_persistent = nc
        counts = np.bincount(group, minlength=len(self.laws))
        #: bounds of the law groups among the persistent contacts; the last (linear) group
        #: grows with the neighbour search's contacts (see :attr:`law_ptr`)
        self._p_law_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        t = self.thickness
        n_kp, n_kh = law_registry.table_widths()
        kp = np.zeros((nc, n_kp))
        rbar = np.zeros(nc)
        cstate = np.full(nc, NEVER_BONDED, np.int8)
        for k, law in enumerate(self.laws):
            rows = slice(int(self._p_law_ptr[k]), int(self._p_law_ptr[k + 1]))
            idx = o[rows]
            if law.linear_part:
                kp[rows, K.K_KN] = m.contact_kn[idx]
                kp[rows, K.K_KS] = m.contact_ks[idx]
                kp[rows, K.K_MU] = m.contact_mu[idx]
            fields = {key: m.contact_field(key)[idx] for key in law.fields}
            law.constants(fields, t, kp[rows])
            if law.bond_radius is not None:
                rbar[rows] = law.bond_radius(fields)
            if law.starts_bonded:
                cstate[rows] = BONDED
        self.kp_p = kp
        self._p_rbar = rbar
        self.cstate_p = cstate
        self.kh_p = np.zeros((nc, n_kh))
        self.brk_step_p = np.full(nc, -1, np.int64)
        self._brk_p = np.zeros((nc, K.N_BRK))

    def contact_history(self, name: str) -> np.ndarray:
        """One named history column of every persistent contact (sorted persistent order;
        0 where the contact's law has none): "linear_fn", "linear_fs", "friction_work" of the
        linear part, and each law's own (``ContactLaw.history_names``: "bond_fn",
        "bond_fs", "bond_moment", "joint_fn", "joint_fs", "joint_un")."""
        from egbm.dem.laws.base import LINEAR_HISTORY

        out = np.zeros(self.n_persistent)
        found = False
        for k, law in enumerate(self.laws):
            rows = slice(int(self._p_law_ptr[k]), int(self._p_law_ptr[k + 1]))
            column = law.history_names.get(name)
            if column is None and law.linear_part:
                column = LINEAR_HISTORY.get(name)
            if column is not None:
                out[rows] = self.kh_p[rows, column]
                found = True
        if not found and name not in LINEAR_HISTORY:
            known = sorted(set(LINEAR_HISTORY).union(*(law.history_names for law in self.laws)))
            raise KeyError(f"no contact history {name!r}; known: {known}")
        return out

    def contact_normal_force_p(self) -> np.ndarray:
        """Normal force [N] of every persistent contact (sorted persistent order): the linear
        part's plus the law's own (bond or joint)."""
        fn = np.zeros(self.n_persistent)
        ptr = self._p_law_ptr
        for k, law in enumerate(self.laws):
            rows = slice(int(ptr[k]), int(ptr[k + 1]))
            if law.linear_part:
                fn[rows] = self.kh_p[rows, K.KH_FNL]
            if law.normal_force_column >= 0:
                fn[rows] = fn[rows] + self.kh_p[rows, law.normal_force_column]
        return fn

    @property
    def law_ptr(self) -> np.ndarray:
        """Bounds of the law groups in the kernel arrays (persistent then dynamic contacts:
        the neighbour search's linear contacts extend the last group)."""
        ptr = self._p_law_ptr.copy()
        ptr[-1] += self.d_ci.size
        return ptr

    def _new_contact_params(self, ci, cj):
        m = self.model
        ma = self._mineral[ci]
        mb = self._mineral[cj]
        emod = 0.5 * (m.mineral_emod[ma] + m.mineral_emod[mb])
        kratio = 0.5 * (m.mineral_kratio[ma] + m.mineral_kratio[mb])
        mu = 0.5 * (m.mineral_mu[ma] + m.mineral_mu[mb])
        ri, rj = self._radius[ci], self._radius[cj]
        kp = np.zeros((ci.size, self.kp_p.shape[1]))
        kp[:, K.K_KN] = 2.0 * np.minimum(ri, rj) * self.thickness * emod / (ri + rj)
        kp[:, K.K_KS] = kp[:, K.K_KN] / kratio
        kp[:, K.K_MU] = mu
        return kp

    def rebuild(self):
        """Neighbour search (cell list + Verlet skin); carries contact histories over."""
        if not np.all(np.isfinite(self._pos)):
            bad = int(self._perm[np.flatnonzero(~np.isfinite(self._pos).all(1))[0]])
            raise SimulationError(f"step {self.step}: particle {bad} has a non-finite position")
        cell = 2.0 * float(self._radius.max()) + self.skin
        pi, pj = K.cell_pairs(self._pos, self._radius, self.skin, cell)
        keys = pi.astype(np.int64) * self.n + pj
        if self.n_persistent:
            loc = np.searchsorted(self._p_keys_sorted, keys)
            loc = np.minimum(loc, self.n_persistent - 1)
            keep = self._p_keys_sorted[loc] != keys
        else:
            keep = np.ones(keys.size, bool)
        pi, pj, keys = pi[keep], pj[keep], keys[keep]
        new_hist = np.zeros((keys.size, self.kh_p.shape[1]))
        if self.d_ci.size:
            old_keys = self.d_ci.astype(np.int64) * self.n + self.d_cj
            loc = np.searchsorted(old_keys, keys)
            loc = np.minimum(loc, old_keys.size - 1)
            hit = old_keys[loc] == keys
            new_hist[hit] = self.d_kh[loc[hit]]
            gone = np.ones(old_keys.size, bool)
            gone[loc[hit]] = False
            self.fric_dyn += float(self.d_kh[gone, K.KH_FRIC].sum())
        self.d_ci, self.d_cj, self.d_kh = pi, pj, new_hist
        self._d_kp = self._new_contact_params(pi, pj)
        self._assemble()
        self._boundary_contacts()
        self._pos0 = self._pos.copy()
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
        self._ci = np.concatenate([self._p_ci, self.d_ci]).astype(np.int32)
        self._cj = np.concatenate([self._p_cj, self.d_cj]).astype(np.int32)
        self.cstate = np.concatenate([self.cstate_p, np.zeros(nd, np.int8)])
        self.kp = np.ascontiguousarray(np.concatenate([self.kp_p, self._d_kp]))
        self.kh = np.ascontiguousarray(np.concatenate([self.kh_p, self.d_kh]))
        self.brk_step = np.concatenate([self.brk_step_p, np.full(nd, -1, np.int64)])
        self.brk = np.ascontiguousarray(np.concatenate([self._brk_p, np.zeros((nd, K.N_BRK))]))
        self._cout = np.zeros((self._ci.size, K.N_COUT))
        self.adj_ptr, self.adj_idx = K.build_adjacency(self.n, self._ci, self._cj)

    def _split(self):
        """Copy the kernel arrays back into their persistent/dynamic parts."""
        npers = self.n_persistent
        self.cstate_p = self.cstate[:npers].copy()
        self.kh_p = self.kh[:npers].copy()
        self.brk_step_p = self.brk_step[:npers].copy()
        self._brk_p = self.brk[:npers].copy()
        self.d_kh = self.kh[npers:].copy()

    def _boundary_contacts(self):
        nb = len(self.boundaries)
        old = {}
        for k in range(self.bc_p.size):
            old[(int(self.bc_p[k]), int(self.bc_b[k]))] = (self.bc_fs[k], self.bc_fn[k])
        ps, bs = [], []
        for b in range(nb):
            row = self.bpar[b]
            if row[K.BP_TYPE] == K.WALL:
                gap = ((self._pos[:, 0] - row[K.BP_X]) * row[K.BP_A]
                       + (self._pos[:, 1] - row[K.BP_Y]) * row[K.BP_B] - self._radius)
            else:
                gap = (np.hypot(self._pos[:, 0] - row[K.BP_X], self._pos[:, 1] - row[K.BP_Y])
                       - self._radius - row[K.BP_A])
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
    def _contact_stiffness(self):
        """(k_normal, k_shear, k_rotation) of every contact for the time step: the linear part
        plus the law's share."""
        nc = self._ci.size
        kn, ks, kr = np.zeros(nc), np.zeros(nc), np.zeros(nc)
        ptr = self.law_ptr
        for k, law in enumerate(self.laws):
            rows = slice(int(ptr[k]), int(ptr[k + 1]))
            if law.linear_part:
                kn[rows] = self.kp[rows, K.K_KN]
                ks[rows] = self.kp[rows, K.K_KS]
            if law.timestep_stiffness is not None:
                own = law.timestep_stiffness(self.kp[rows], self.cstate[rows] == BONDED)
                kn[rows] += own[0]
                ks[rows] += own[1]
                kr[rows] += own[2]
        return kn, ks, kr

    def _particle_timesteps_internal(self) -> np.ndarray:
        kt, kr = K.particle_stiffness(self.n, self._radius, self._ci, self._cj,
                                      *self._contact_stiffness(), self.bc_p, self.bc_b,
                                      self.bpar)
        with np.errstate(divide="ignore"):
            dtt = np.sqrt(self._mass / kt)
            dtr = np.sqrt(self._inertia / kr)
        return np.minimum(dtt, dtr)

    def _scale_masses(self, quantile: float) -> None:
        """Per-particle density scaling: raise the mass and inertia of every particle whose
        stable step is below the ``quantile`` of all particles' steps so that it reaches it.

        The global step is then that quantile instead of the minimum, so the few smallest or
        stiffest particles no longer set the cost of every step. The added inertia only
        matters where accelerations do, so it is acceptable for quasi-static tests when the
        load/support balance at the peak still holds; :attr:`added_mass_fraction` reports
        the mass added over the real total.
        """
        if not 0.0 < quantile <= 1.0:
            raise ValueError(f"mass_scaling_quantile must lie in (0, 1], got {quantile}")
        dts = self._particle_timesteps_internal()
        free = ~self._fixed & np.isfinite(dts)
        if not np.any(free):
            return
        target = float(np.quantile(dts[free], quantile))
        factor = np.ones(self.n)
        low = free & (dts < target)
        factor[low] = (target / dts[low]) ** 2
        real = float(self._mass.sum())
        self._mass = self._mass * factor
        self._inertia = self._inertia * factor
        self._inv_mass = 1.0 / self._mass
        self._inv_inertia = 1.0 / self._inertia
        self.added_mass_fraction = float(self._mass.sum()) / real - 1.0

    def particle_timesteps(self) -> np.ndarray:
        """Per-particle stable step min(sqrt(m/K_t), sqrt(I/K_r)) [s] (inf if unconnected),
        model order."""
        return self._particle_timesteps_internal()[self._inv]

    def critical_dt(self) -> float:
        """The critical time step min_i dt_i [s] from actual masses and stiffnesses."""
        dts = self._particle_timesteps_internal()
        dts = dts[~self._fixed] if np.any(~self._fixed) else dts
        crit = float(dts.min()) if dts.size else math.inf
        if not math.isfinite(crit):
            # nothing connected yet: the stiffest contact law the model could form
            ptr = self.law_ptr
            lin = np.concatenate([np.arange(ptr[k], ptr[k + 1]) for k, law in
                                  enumerate(self.laws) if law.linear_part]).astype(np.int64)
            kmax = float(self.kp[lin, K.K_KN].max()) if lin.size else 0.0
            kmax = max(kmax, float(self.bpar[:, K.BP_KN].max()) if self.bpar.size else 0.0,
                       2.0 * self.thickness * float(self.model.mineral_emod.max()))
            crit = float(np.min(np.sqrt(self._mass / (2.0 * kmax))))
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
        [N] (force each boundary exerts on the specimen).

        Raises
        ------
        SimulationError
            Naming the step and the particle (model id) when a velocity becomes non-finite or
            too large for the time step, or two particles overlap by more than the limit.
        """
        import numba

        threaded = self._use_parallel()
        prange_kernels = threaded or self._ci.size >= PRANGE_MIN_CONTACTS
        threads = numba.get_num_threads()
        if prange_kernels and not threaded:
            numba.set_num_threads(1)
        try:
            return self._run(nsteps, prange_kernels, threaded)
        finally:
            numba.set_num_threads(threads)

    def set_damping_memory(self, seconds: float) -> None:
        """Use *relative* local damping: the damping sign comes from each particle's velocity
        relative to its own running mean over about ``seconds`` [s] (exponential memory),
        not from the velocity itself; 0 restores the classic law (PFC's local damping).

        Classic local damping F_d = -alpha |F| sign(v) acts as a drag of alpha |F| on every
        particle that drifts steadily (sign(v) fixed) while its unbalanced force flickers, as
        in any slowly loaded specimen; taking the sign from the fluctuation v - <v> damps the
        flicker the same way without resisting the drift (docs/decisions/dem.md).
        """
        if not (seconds >= 0 and math.isfinite(seconds)):
            raise ValueError(f"damping memory must be a finite time >= 0 s, got {seconds}")
        if seconds > 0 and self.damping_memory == 0:
            self._vel_ref[:] = self._vel
            self._omg_ref[:] = self._omg
        elif seconds == 0:
            self._vel_ref[:] = 0.0
            self._omg_ref[:] = 0.0
        self.damping_memory = float(seconds)

    def _ref_rate(self) -> float:
        if self.damping_memory <= 0:
            return 0.0
        return min(1.0, self.dt / self.damping_memory)

    def _particle_table(self):
        return K.Particles(self._pos, self._vel, self._rot, self._omg, self._radius,
                           self._inv_mass, self._inv_inertia, self._fixed, self._force,
                           self._moment, self._pos0, self.damp_work, self.fixed_work,
                           self._vel_prev, self._omg_prev, self._vel_ref, self._omg_ref)

    def _contact_table(self, **replace):
        """The kernels' contact table; ``replace`` swaps arrays (copies for a side pass)."""
        table = K.Contacts(self._ci, self._cj, self.cstate, self.kp, self.kh, self._cout,
                           self.brk_step, self.brk, self.law_ptr, self._kernels.overlap_rule,
                           self.adj_ptr, self.adj_idx)
        return table._replace(**replace) if replace else table

    def _boundary_table(self):
        return K.Boundaries(self.bpar, self.bc_p, self.bc_b, self.bc_fs, self.bc_fn,
                            self.breact, self.bfric, self.bwork, self.bdisp)

    def contact_pass(self, table, cout, parallel, pos=None):
        """One contact evaluation at zero increment on ``table`` (a :data:`kernels.Contacts`,
        usually with copied history) at positions ``pos`` (default: the current ones), forces
        into ``cout``; returns the bad contact or -1."""
        return self._kernels.contact_pass(
            self.step, 0.0, self._pos if pos is None else pos, self._vel, self._omg,
            self._radius, table.ci, table.cj,
            table.cstate, table.kp, table.kh, table.brk_step, table.brk, table.law_ptr,
            table.overlap_rule, self.overlap_limit, cout, parallel)

    def _run(self, nsteps, prange_kernels, threaded):
        nb = len(self.boundaries)
        log = np.zeros((nsteps, nb, 2))
        done = 0
        while done < nsteps:
            new_mask, new_vel, new_omg = self._pending_velocity()
            code, ndone, index = self._kernels.run_steps(
                nsteps - done, self.step, self.dt, self.damping, self._particle_table(),
                self._contact_table(), self._boundary_table(), 0.5 * self.skin,
                self.speed_frac, self.overlap_limit, log[done:], self.fresh and done == 0,
                new_mask, new_vel, new_omg, prange_kernels, threaded, self._ref_rate())
            self.fresh = False
            self._pending = None
            self.step += ndone
            done += ndone
            if code == K.BAD_PARTICLE:
                self._split()
                k = int(index)
                p = int(self._perm[k])
                raise SimulationError(
                    f"step {self.step}: particle {p} at ({self._pos[k, 0]:.6g}, "
                    f"{self._pos[k, 1]:.6g}) m has velocity ({self._vel[k, 0]:.4g}, "
                    f"{self._vel[k, 1]:.4g}) m/s, spin {self._omg[k]:.4g} rad/s: non-finite or "
                    f"more than {self.speed_frac:g} radius per step (dt = {self.dt:.4g} s); "
                    "the time step is probably too large")
            if code == K.BAD_OVERLAP:
                self._split()
                c = int(index)
                i, j = int(self._ci[c]), int(self._cj[c])
                dist = float(np.hypot(*(self._pos[j] - self._pos[i])))
                raise SimulationError(
                    f"step {self.step}: particles {int(self._perm[i])} and "
                    f"{int(self._perm[j])} overlap by "
                    f"{self._radius[i] + self._radius[j] - dist:.4g} m, more than "
                    f"{self.overlap_limit:g} x the smaller radius")
            if code == K.NEEDS_REBUILD:
                self._split()
                self.rebuild()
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
        """Crack-log rows (docs/run-format.md cracks.csv) of persistent contacts ``idx``
        (particle ids in the model's order)."""
        m = self.model
        rows = []
        for c in idx:
            mc = int(self.p_order[c])
            i, j = int(m.contact_i[mc]), int(m.contact_j[mc])
            law = law_registry.law_of_code(int(self.p_model[c]))
            step = int(self.brk_step_p[c])
            b = self._brk_p[c]
            rows.append({
                "step": step, "time_s": None,
                "x_m": b[K.B_X], "y_m": b[K.B_Y], "nx": b[K.B_NX], "ny": b[K.B_NY],
                "size_m": 2.0 * float(self._p_rbar[c]),
                "kind": law.crack_kind,
                "mode": "tensile" if self.cstate_p[c] == BROKEN_TENSION else "shear",
                "particle_i": i, "particle_j": j,
                "mineral_i": int(m.particle_mineral[i]), "mineral_j": int(m.particle_mineral[j]),
                "grain_i": int(m.particle_grain[i]), "grain_j": int(m.particle_grain[j]),
                "dfn_weakened": bool(m.dfn_weakened[mc]),
                "load_N": None if load_of_step is None else float(load_of_step(step)),
                "energy_J": b[K.B_ENERGY],
                # the trial forces of the breaking step, in the bond's (joint's) own frame:
                # what the strength criterion was tested against
                "fn_N": b[K.B_FN], "fs_N": b[K.B_FS], "moment_Nm": b[K.B_M],
            })
        return rows

    def energies(self) -> dict:
        """Energy bookkeeping at the last completed step [J].

        kinetic (velocities averaged to the integer step), strain (stored in contacts, bonds,
        joints and boundary contacts), friction and damping (dissipated, positive),
        bond_break (strain energy of bonds at the moment they broke), boundary_work (work done
        on the specimen by walls, rollers and fixed particles).
        """
        free = ~self._fixed
        vmid = 0.5 * (self._vel + self._vel_prev)
        wmid = 0.5 * (self._omg + self._omg_prev)
        kinetic = 0.5 * float(np.sum(self._mass[free] * (vmid[free] ** 2).sum(1))
                              + np.sum(self._inertia[free] * wmid[free] ** 2))
        h, p = self.kh, self.kp
        ptr = self.law_ptr
        lin = np.zeros(h.shape[0], bool)
        for k, law in enumerate(self.laws):
            lin[ptr[k]:ptr[k + 1]] = law.linear_part
        # the linear parts first, then each law's own energy, in registry order
        strain_sum = np.where(lin, linear_energy(p, h), 0.0).sum()
        for k, law in enumerate(self.laws):
            if law.energy is not None:
                rows = slice(int(ptr[k]), int(ptr[k + 1]))
                strain_sum = strain_sum + law.energy(p[rows], h[rows],
                                                     self.cstate[rows] == BONDED).sum()
        e_bc = 0.0
        if self.bc_p.size:
            kn = self.bpar[self.bc_b, K.BP_KN]
            ks = self.bpar[self.bc_b, K.BP_KS]
            e_bc = float(np.sum(0.5 * self.bc_fn ** 2 / kn + 0.5 * self.bc_fs ** 2 / ks))
        strain = float(strain_sum) + e_bc
        friction = float(h[:, K.KH_FRIC].sum()) + self.fric_dyn + float(self.bfric.sum())
        damping = -float(self.damp_work.sum())
        broken = self.brk_step_p >= 0
        bond_break = float(self._brk_p[broken, K.B_ENERGY].sum())
        boundary = float(self.bwork.sum()) - float(self.fixed_work.sum())
        return {"kinetic": kinetic, "strain": strain, "friction": friction, "damping": damping,
                "bond_break": bond_break, "boundary_work": boundary}

    def set_particle_velocity(self, index, velocity=None, spin=None) -> None:
        """Set velocities [m/s] and/or spins [rad/s] of particles ``index`` (model ids: int,
        int array or (N,) bool mask) for the coming steps (for fixed particles: their
        prescribed motion)."""
        if self._pending is None:
            self._pending = (np.zeros(self.n, np.bool_), self._vel.copy(), self._omg.copy())
        mask, vel, omg = self._pending
        internal = self._inv[np.arange(self.n)[index]]
        mask[internal] = True
        if velocity is not None:
            vel[internal] = velocity
        if spin is not None:
            omg[internal] = spin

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

    def state_model_order(self) -> dict:
        """Particle state in the model's order: ``pos``, ``vel``, ``rot``, ``omg`` (copies)."""
        return {"pos": self.pos, "vel": self.vel, "rot": self.rot, "omg": self.omg}

    # ------------------------------------------------------------------ checkpoint
    def get_state(self) -> dict:
        """All mutable state as a dict of numpy arrays (for checkpoints; ``np.savez`` can
        write it). Restoring it with :meth:`set_state` into a Simulation built from the same
        model and boundaries continues bitwise as if never interrupted."""
        st = {k: np.array(getattr(self, attr), copy=True) for k, attr in _STATE_FIELDS.items()}
        st["scalars"] = np.array([self.step, self._time_base, self.dt, self.dt_critical,
                                  self.rebuilds, self._step_base], float)
        st["step_int"] = np.array(self.step, np.int64)
        st["state_version"] = np.array(STATE_VERSION, np.int64)
        st["perm"] = self._perm.copy()
        return st

    def set_state(self, st: dict) -> None:
        """Restore a state saved by :meth:`get_state` (same model and boundaries).

        Raises
        ------
        ValueError
            If a key is missing, has the wrong shape or dtype kind, holds non-finite numbers
            where finite ones are required, or the state belongs to another model (particle
            count or internal order differ). The Simulation is left unchanged then.
        """
        def need(key):
            if key not in st:
                raise ValueError(f"checkpoint state: missing `{key}` (truncated or not an "
                                 "egbm-dem checkpoint)")
            return np.asarray(st[key])

        version = int(need("state_version"))
        if version != STATE_VERSION:
            raise ValueError(f"checkpoint state: state_version {version}, this engine reads "
                             f"{STATE_VERSION}")
        perm = need("perm")
        if perm.shape != self._perm.shape or not np.array_equal(perm, self._perm):
            raise ValueError(f"checkpoint state: written for another model (particle order "
                             f"of {perm.shape[0]} particles, this model has {self.n})")
        fixed_shape = {"pos": (self.n, 2), "vel": (self.n, 2), "vel_prev": (self.n, 2),
                       "pos0": (self.n, 2), "rot": (self.n,), "omg": (self.n,),
                       "omg_prev": (self.n,), "damp_work": (self.n,), "fixed_work": (self.n,),
                       "vel_ref": (self.n, 2), "omg_ref": (self.n,),
                       "cstate_p": (self.n_persistent,), "kh_p": (self.n_persistent, self.kh_p.shape[1]),
                       "brk_step_p": (self.n_persistent,),
                       "brk_p": (self.n_persistent, K.N_BRK), "bpar": self.bpar.shape,
                       "bwork": self.bwork.shape, "bfric": self.bfric.shape,
                       "bdisp": self.bdisp.shape, "fric_dyn": ()}
        new = {}
        for k, attr in _STATE_FIELDS.items():
            val = need(k)
            want = fixed_shape.get(k)
            if want is not None and val.shape != want:
                raise ValueError(f"checkpoint state: `{k}` has shape {val.shape}, expected "
                                 f"{want}")
            if val.dtype.kind == "f" and not np.all(np.isfinite(val)):
                raise ValueError(f"checkpoint state: `{k}` holds non-finite values")
            new[attr] = val.copy() if val.ndim else float(val)
        nd = new["d_ci"].shape[0]
        if new["d_cj"].shape != (nd,) or new["d_kh"].shape != (nd, self.kh_p.shape[1]):
            raise ValueError("checkpoint state: dynamic contact arrays d_ci, d_cj, d_kh "
                             "disagree in length")
        if nd and (new["d_ci"].min() < 0 or new["d_cj"].max() >= self.n):
            raise ValueError("checkpoint state: `d_ci`/`d_cj` index particles out of range")
        nbc = new["bc_p"].shape[0]
        if any(new[k].shape != (nbc,) for k in ("bc_b", "bc_fs", "bc_fn")):
            raise ValueError("checkpoint state: boundary contact arrays disagree in length")
        scalars = need("scalars")
        if scalars.shape != (6,) or not np.all(np.isfinite(scalars)):
            raise ValueError("checkpoint state: `scalars` must hold 6 finite numbers")
        for attr, val in new.items():
            setattr(self, attr, val)
        self.d_ci = self.d_ci.astype(np.int32)
        self.d_cj = self.d_cj.astype(np.int32)
        self.bc_p = self.bc_p.astype(np.int32)
        self.bc_b = self.bc_b.astype(np.int32)
        self.step = int(need("step_int"))
        _, time_base, dt, self.dt_critical, rebuilds, step_base = (float(x) for x in scalars)
        self._dt = dt
        self._time_base = time_base
        self._step_base = int(step_base)
        self.rebuilds = int(rebuilds)
        self._d_kp = self._new_contact_params(self.d_ci, self.d_cj)
        self.fresh = False
        self._pending = None
        self._assemble()

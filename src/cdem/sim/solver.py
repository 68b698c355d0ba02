"""Orchestration of a CDEM impact run: state, time loop, statistics.

The kernels in :mod:`cdem.sim.kernels` do one explicit step; this module sets up the
blocks and springs from a mesh and the :class:`~cdem.sim.parameters.Parameters` of a
config (MODEL.md §2, §8), chooses the stable time step, runs the loop, samples the
energy and damage statistics of MODEL.md §4–5 at a fixed output interval, and returns
an xarray Dataset.
"""

from __future__ import annotations

import math
import time as _time

import numpy as np

from cdem.config import choices
from cdem.errors import CdemError
from cdem.variables import ENERGIES

from . import kernels
from . import nonlocal_rate as nl
from .parameters import (  # noqa: F401  (re-exported: cdem.sim.solver.Parameters is the public path)
    Parameters,
    strength_factors,
    tuler_butcher_integral,
    tuler_butcher_onset,
    weibull_strength_factors,
)
from .topology import Blocks, build_blocks

#: numerics.damping's forms (the schema's enum)
DAMPING_FORMS = choices("numerics", "damping")
RATE_MEMORIES = choices("numerics", "strain_rate_memory")
STRENGTH_ONSETS = choices("material", "strength_onset")

#: fixed node chunks of the largest-speed reduction (kernels.chunk_max_speed2)
CHUNKS = 256


class SimulationDiverged(RuntimeError):
    """The explicit integration blew up (non-finite state or runaway energy)."""


class Simulation:
    """State of one CDEM model and the explicit time loop.

    ``Simulation(blocks, params)`` allocates the state (at rest, reference positions);
    set ``sim.v`` for the initial velocity, then call :meth:`step` or :meth:`run`.
    The rigid plane z = 0 acts on every node; ``wall=False`` removes it.
    """

    def __init__(self, blocks: Blocks, params: Parameters, wall: bool = True, dt: float | None = None):
        self.blocks, self.params, self.wall = blocks, params, wall
        b, p = blocks, params
        nn, ns = b.n_nodes, b.n_springs
        # springs: kn = alpha M / L per unit area (MODEL.md §2), ks = kn G / M
        self.k_normal = p.spring_stiffness_factor * p.p_wave_modulus / b.spring_length * b.spring_area
        self.shear_ratio = p.shear_modulus / p.p_wave_modulus
        self.mass = np.tile(p.density * b.volume / 4.0, 4)
        # rigid plane: penalty k_w = beta E h_min of the node's block
        self.k_wall = np.tile(
            p.wall_stiffness_factor * p.youngs_modulus * b.h_min if wall else np.zeros(b.n_tets), 4
        )  # per node
        self.tan_phi = math.tan(math.radians(p.friction_angle))
        # the interface springs as three records (kernels.SpringGeometry, SpringState, InterfaceLaw)
        # each face's static-strength factor w (σt0 w, c0 w): 1, or a Weibull draw
        self.strength_factor = strength_factors(b, p)
        self.geometry = kernels.SpringGeometry(
            b.spring_a, b.spring_b, b.spring_area, b.spring_length, self.k_normal, self.strength_factor
        )
        tuler_butcher = p.strength_onset == "tuler_butcher"
        if p.strength_onset not in STRENGTH_ONSETS:
            raise CdemError(
                f"material.strength_onset = {p.strength_onset!r}: must be one of {', '.join(STRENGTH_ONSETS)}"
            )
        # eq. (5)'s rate from the state (a rate measure's pass), unless the spring's own current
        # rate is meant or the Tuler-Butcher onset replaces eq. (5)
        rate_from_state = not tuler_butcher and not (
            p.strain_rate_measure == "spring" and p.strain_rate_memory == "current"
        )
        self.law = kernels.InterfaceLaw(
            fracture=bool(p.fracture),
            shear_ratio=float(self.shear_ratio),
            tensile_strength=float(p.tensile_strength),
            cohesion=float(p.cohesion),
            tan_phi=float(self.tan_phi),
            gf_t=float(p.tensile_fracture_energy),
            gf_s=float(p.shear_fracture_energy),
            e_t=float(p.rate_exponent_tensile),
            e_s=float(p.rate_exponent_shear),
            rate_scaled_gf=bool(p.rate_scaled_fracture_energy),
            rate_from_state=rate_from_state,
            monotone_rate=rate_from_state and p.strain_rate_memory == "max",
            tuler_butcher=tuler_butcher,
            tb_exponent=float(p.tuler_butcher_exponent),
            tb_integral_t=tuler_butcher_integral(p, "tensile"),
            tb_integral_c=tuler_butcher_integral(p, "shear"),
        )
        if p.strain_rate_measure not in kernels.RATE_MEASURES:
            raise CdemError(
                f"numerics.strain_rate_measure = {p.strain_rate_measure!r}: must be one of "
                f"{', '.join(kernels.RATE_MEASURES)}"
            )
        if p.damping not in DAMPING_FORMS:
            raise CdemError(f"numerics.damping = {p.damping!r}: must be one of {', '.join(DAMPING_FORMS)}")
        self.rate_measure = kernels.RATE_MEASURES[p.strain_rate_measure]
        if p.strain_rate_memory not in RATE_MEMORIES:
            raise CdemError(
                f"numerics.strain_rate_memory = {p.strain_rate_memory!r}: must be one of {', '.join(RATE_MEMORIES)}"
            )
        self.rate_grid = None  # the non-local measure's averaging grid (cdem.sim.nonlocal_rate)
        if self.rate_measure == kernels.RATE_NONLOCAL or p.strain_rate_memory == "filtered":
            if p.strain_rate_length is None:
                raise CdemError(
                    f"numerics.strain_rate_measure = {p.strain_rate_measure}, strain_rate_memory = "
                    f"{p.strain_rate_memory}: needs numerics.strain_rate_length"
                )
            if self.rate_measure != kernels.RATE_NONLOCAL:
                raise CdemError("numerics.strain_rate_memory = filtered: only with strain_rate_measure = nonlocal")
            self.rate_grid = nl.rate_grid(b, p.strain_rate_length)
            self.rate_relaxation_time = p.strain_rate_length / math.sqrt(p.p_wave_modulus / p.density)  # ℓ / c_p
            self.all_faces_live = np.ones(b.n_faces, np.int8)
        from .stable_step import apply_mass_scaling

        apply_mass_scaling(self)  # numerics.mass_scaling_*: self.mass, lumped_mass, added_mass_fraction
        self.dt_critical = self.critical_time_step()
        if not 0.0 < p.time_step_factor <= 1.0:
            raise CdemError(
                f"numerics.time_step_factor = {p.time_step_factor}: must be in (0, 1]; above 1 the explicit "
                f"scheme exceeds its stability limit (critical step {self.dt_critical:.3e} s)"
            )
        self.dt = p.time_step_factor * self.dt_critical if dt is None else float(dt)
        # state
        self.x = b.x0.copy()
        self.v = np.zeros((3, nn))
        self.f_block = np.zeros((3, nn))
        self.w_block = np.zeros(b.n_tets)
        self.v_mid = np.zeros((3, nn))
        self.normal = np.zeros((3, b.n_faces))  # current unit normal of block A's face of every interface
        self.springs = kernels.undamaged_springs(
            ns, p.tensile_strength * self.strength_factor, p.cohesion * self.strength_factor
        )
        self.active = np.zeros(ns, np.bool_)  # scratch: springs handed to kernels.spring_law
        # broken pairs certain to stay apart are skipped until the nodes have moved that far
        # (kernels.spring_law); derived, not state: a restart checks every pair again
        self.skip_until = np.zeros(ns)
        self.travel = 0.0  # bound on any node's displacement since the start (sum of max |v| dt)
        self.skip_idle_pairs = True  # False: every broken pair through the full law (same results, slower)
        self.snapshots: list = []  # full-state outputs of run() (snapshot_times)
        self.chunk_speed2 = np.zeros(CHUNKS)
        self.block_speed2 = np.zeros(b.n_tets)  # largest |v|² of each block's corners (deformation damping)
        # rate measures from the blocks' velocity gradients: L of each block once per step
        self.grad_v = np.zeros((b.n_tets, 9))  # block-major: one block's L is contiguous
        self.face_live = np.ones(b.n_faces, np.int8)
        # reference velocity of the local damping per block: 0 (classical) or the block's mean
        self.v_damping_ref = np.zeros((3, b.n_tets if p.damping == "local_relative" else 1))
        # its column for each node: the node's block (node p is a corner of block p mod n_tets), or 0
        self.node_damping_ref = (np.arange(nn) % self.v_damping_ref.shape[1]).astype(np.int32)
        self.wall_fn = np.zeros(nn)
        self.wall_ft = np.zeros((2, nn))
        self.w_wall_friction = np.zeros(nn)
        self.w_damping = np.zeros(nn)
        self.time = 0.0
        self.n_steps = 0

    # ------------------------------------------------------------------ time step
    def critical_time_step(self, method: str | None = None) -> float:
        """Critical step 2/omega_max (MODEL.md §2) by ``numerics.time_step_method``.

        ``"bound"``: the smallest critical step over all nodes; omega² of a node bounds
        the sum of its block's (2 c_p / h_min)² and the Gershgorin bound of its springs
        and wall, (2 Σ k_spring + k_wall) / m, using λmax(A + B) <= λmax(A) + λmax(B).
        ``"power"``: omega_max of the linearised model itself, by a Lanczos iteration
        (:mod:`cdem.stable_step`; its record goes to ``self.stable_step_info``).
        """
        method = self.params.time_step_method if method is None else method
        if method == "power":
            from .stable_step import power_time_step

            dt, self.stable_step_info = power_time_step(self)
            return dt
        if method != "bound":
            raise CdemError(f"numerics.time_step_method = {method!r}: must be 'bound' or 'power'")
        if self.mass is not self.lumped_mass:  # mass-scaled: the block term scales with 1/m too
            from .stable_step import node_stiffness

            return float(2.0 / math.sqrt((node_stiffness(self) / self.mass).max()))
        b, p = self.blocks, self.params
        c_p = math.sqrt(p.block_p_wave_modulus / p.density)  # the blocks' wave speed
        omega_block = np.tile(2.0 * c_p / b.h_min, 4)
        k_node = self.k_wall.copy()
        np.add.at(k_node, b.spring_a, 2.0 * self.k_normal)
        np.add.at(k_node, b.spring_b, 2.0 * self.k_normal)
        omega2 = omega_block**2 + k_node / self.mass
        return float(2.0 / math.sqrt(omega2.max()))

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1, record_last: bool = False) -> None:
        """Advance ``n`` explicit steps; with ``record_last`` the last step stores the
        block strain energies and mid-step velocities used by :meth:`statistics`."""
        b, p = self.blocks, self.params
        block_kernel = kernels.block_forces if p.objective_stress else kernels.block_forces_small_strain
        for i in range(n):
            record = record_last and i == n - 1
            block_kernel(
                self.x, b.grad, b.volume, p.block_lambda, p.block_shear_modulus, self.f_block, self.w_block, record
            )
            self.update_springs(self.v, self.dt, skip_idle=self.skip_idle_pairs)
            if p.damping == "deformation" and p.local_damping > 0.0:  # c_d = 0: every form is no damping
                self.deformation_damped_update(record)
                continue
            if p.damping == "local_relative":
                kernels.block_mean_velocity(self.v, self.v_damping_ref)
            kernels.node_update(
                self.x,
                self.v,
                self.dt,
                self.f_block,
                self.spring_force,
                b.node_spring,
                b.node_sign,
                self.mass,
                self.k_wall,
                p.wall_friction,
                self.wall_fn,
                self.wall_ft,
                self.w_wall_friction,
                p.local_damping,
                self.w_damping,
                self.v_mid,
                record,
                self.v_damping_ref,
                self.node_damping_ref,
            )
            self.after_node_update()
        self.n_steps += n
        self.time = self.n_steps * self.dt

    def after_node_update(self, speed2: np.ndarray | None = None) -> None:
        """The bound on any node's travel since the start, for the idle-pair skipping, from
        the largest |v|² in ``speed2`` (the blocks', from the deformation-damped update) or,
        without it, of the fixed node chunks."""
        if speed2 is None:
            kernels.chunk_max_speed2(self.v, self.chunk_speed2)
            speed2 = self.chunk_speed2
        self.travel += math.sqrt(speed2.max()) * self.dt

    def deformation_damped_update(self, record: bool) -> None:
        """The node update with ``numerics.damping: deformation`` (momentum-conserving)."""
        b, p = self.blocks, self.params
        kernels.unbalanced_forces(
            self.x,
            self.v,
            self.dt,
            self.f_block,
            self.spring_force,
            b.node_spring,
            b.node_sign,
            self.k_wall,
            p.wall_friction,
            self.wall_fn,
            self.wall_ft,
            self.w_wall_friction,
        )
        kernels.deformation_damped_update(
            self.x, self.v, self.dt, self.f_block, self.mass, p.local_damping, self.w_damping, self.v_mid, record,
            self.block_speed2,
        )  # fmt: skip
        self.after_node_update(self.block_speed2)

    def update_springs(self, v: np.ndarray, dt: float, skip_idle: bool = False) -> None:
        """Interface springs for the node velocities ``v`` over ``dt`` (eqs. 2-5):
        face normals, the vectorised elastic trial, then the full law where needed.

        ``skip_idle`` (the time loop's own steps only, where ``travel`` bounds the
        displacements): broken pairs certain to be apart are left out of the full law."""
        b = self.blocks
        kernels.face_normals(self.x, b.face_nodes, self.normal)
        if self.rate_grid is not None:  # the non-local measure: every block's L, averaged over ℓ
            p, g = self.params, self.rate_grid
            kernels.block_velocity_gradients(self.x, v, b.grad, b.block_faces, self.all_faces_live, self.grad_v)
            nl.spread(self.grad_v, g.block_cell, g.block_weight, g.field)
            st = self.springs
            if p.strain_rate_jumps:  # the interfaces' share of the material's rate (off: a diagnostic)
                nl.spread_jumps(
                    v, self.normal, b.spring_a, b.spring_b, b.face_area, st.broken, g.face_cell, g.face_weight, g.field
                )
            nl.convolve(g.field, g.scratch, g.taps)
            relax = -math.expm1(-dt / self.rate_relaxation_time) if p.strain_rate_memory == "filtered" else 1.0
            nl.face_rates(
                g.field, g.face_cell, g.face_weight, g.face_volume, self.normal, self.springs,
                p.strain_rate_memory == "max", relax,
            )  # fmt: skip
        elif self.law.rate_from_state:  # eq. (5)'s rates by numerics.strain_rate_measure
            if self.rate_measure != kernels.RATE_SPRING:
                kernels.block_velocity_gradients(self.x, v, b.grad, b.block_faces, self.face_live, self.grad_v)
            kernels.interface_strain_rates(
                self.x,
                v,
                b.grad,
                self.normal,
                b.face_tets,
                self.geometry,
                self.springs,
                self.rate_measure,
                self.params.strain_rate_memory == "max",
                self.grad_v,
                self.face_live,
            )
        travel = self.travel if skip_idle else math.inf  # inf: nothing skipped, no skip recorded
        kernels.elastic_springs(
            v, dt, self.normal, self.geometry, self.springs, self.law, self.active, self.skip_until, travel
        )
        active = np.flatnonzero(self.active).astype(np.int32)
        kernels.spring_law(
            self.x, v, dt, self.normal, self.geometry, self.springs, self.law, active, self.skip_until, travel
        )

    def __getattr__(self, name):
        """The spring state's arrays by name (``sim.fn``, ``sim.broken``...; ``spring_force`` is
        ``springs.force``)."""
        springs = self.__dict__.get("springs")
        if springs is not None:
            if name == "spring_force":
                return springs.force
            if name in springs._fields:
                return getattr(springs, name)
        raise AttributeError(f"{type(self).__name__!s} has no attribute {name!r}")

    # ------------------------------------------------------------------ statistics
    def damage_factors(self, state: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Tensile and shear damage factors per spring, eqs. (20)-(21).

        F_dt = 1 − σt/σt_peak = σt_peak u_pn / (2 Gft) (linear softening), likewise
        F_dc; both are 1 on a broken spring.  Of the current state, or of a
        :meth:`snapshot` given as ``state``.
        """
        p = self.params
        g = (lambda name: state[name]) if state is not None else (lambda name: getattr(self, name))
        peak_t, peak_c = g("peak_t"), g("peak_c")
        w = self.strength_factor
        gft = p.tensile_fracture_energy * (peak_t / (p.tensile_strength * w) if p.rate_scaled_fracture_energy else 1.0)
        gfs = p.shear_fracture_energy * (peak_c / (p.cohesion * w) if p.rate_scaled_fracture_energy else 1.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            f_dt = np.where(gft > 0, peak_t * g("u_pn") / (2.0 * gft), 0.0)
            f_dc = np.where(gfs > 0, peak_c * g("u_ps") / (2.0 * gfs), 0.0)
        broken = g("broken") != 0
        f_dt = np.where(broken, 1.0, np.clip(f_dt, 0.0, 1.0))
        f_dc = np.where(broken, 1.0, np.clip(f_dc, 0.0, 1.0))
        return f_dt, f_dc

    def statistics(self) -> dict:
        """Energies (J), fracture and damage degree, wall force at the current step.

        Uses the block energies and mid-step velocities of the last recorded step.
        """
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging state is reported by _check_blowup
            return self._statistics()

    def _statistics(self) -> dict:
        b = self.blocks
        area = b.spring_area
        ke_node = 0.5 * self.mass * np.einsum("ij,ij->j", self.v_mid, self.v_mid)
        v_block = self.v_mid.reshape(3, 4, b.n_tets).mean(axis=1)
        ke_block = 0.5 * self.params.density * b.volume * np.einsum("ij,ij->j", v_block, v_block)
        ks = self.shear_ratio * self.k_normal
        spring_strain = 0.5 * (self.fn**2 / self.k_normal + np.einsum("ij,ij->j", self.fs, self.fs) / ks)
        kw = self.k_wall
        with np.errstate(divide="ignore", invalid="ignore"):
            wall_strain = np.where(kw > 0, 0.5 * (self.wall_fn**2 + (self.wall_ft**2).sum(axis=0)) / kw, 0.0)
        f_dt, f_dc = self.damage_factors()
        total_area = area.sum()
        out = {
            "kinetic_energy": ke_node.sum(),
            "kinetic_energy_block": ke_block.sum(),
            "element_strain_energy": self.w_block.sum(),
            "spring_strain_energy": spring_strain.sum(),
            "spring_fracture_energy": self.w_fracture.sum(),
            "friction_energy": self.w_friction.sum(),
            "damping_energy": self.w_damping.sum(),
            "wall_strain_energy": wall_strain.sum(),
            "wall_friction_energy": self.w_wall_friction.sum(),
            "fracture_degree": (area * (self.broken != 0)).sum() / total_area if total_area > 0 else 0.0,  # eq. 16
            "damage_degree": (area * np.maximum(f_dt, f_dc)).sum() / total_area if total_area > 0 else 0.0,  # eq. 17
            "wall_force": self.wall_fn.sum(),
        }
        out["total_energy"] = sum(out[k] for k in ENERGIES)
        return out

    def kinetic_energy_now(self) -> float:
        return float(0.5 * (self.mass * (self.v**2).sum(axis=0)).sum())

    # ------------------------------------------------------------------ loop
    # state that carries over from step to step (all else is recomputed every step)
    STATE = (
        "x",
        "v",
        "fn",
        "fs",
        "u_pn",
        "u_ps",
        "softening_t",
        "softening_c",
        "peak_t",
        "peak_c",
        "broken",
        "strength_t",
        "strength_c",
        "rate_t",
        "rate_c",
        "onset_t",
        "onset_c",
        "w_fracture",
        "w_friction",
        "spring_force",
        "wall_fn",
        "wall_ft",
        "w_wall_friction",
        "w_damping",
    )

    SNAPSHOT = ("x", "v", "broken", "u_pn", "u_ps", "peak_t", "peak_c")

    def snapshot(self) -> dict:
        """Copy of the state fields a full-state output needs, at the current step."""
        snap = {name: getattr(self, name).copy() for name in self.SNAPSHOT}
        snap["time"] = self.time
        return snap

    def run(
        self,
        duration: float,
        output_interval: float,
        progress=None,
        checkpoint=None,
        snapshot_times=(),
        settle: tuple[float, float] | None = None,
    ) -> dict:
        """Integrate to ``duration``, sampling statistics every ``output_interval``.

        Returns a dict of numpy arrays over the output times (including t = 0).  Raises
        :class:`SimulationDiverged` when the state becomes non-finite or the total
        energy exceeds ``blowup_energy_factor`` × the initial kinetic energy.
        ``progress(t, steps, total, wall)`` is called at every output time.  With a
        :class:`Checkpoint`, the full state is saved every ``checkpoint.interval`` of
        simulated time and a run restarted with the same inputs resumes from the last
        save; the result is bit-identical to an uninterrupted run.  At the first step at
        or after each of ``snapshot_times`` the state is copied into ``self.snapshots``.
        With ``settle`` = (window, tolerance) the run ends at the first output time at which
        it has settled (:func:`settled`); ``self.settled_at`` is that time (None otherwise).
        """
        if output_interval <= 0 or duration <= 0:
            raise CdemError("duration and output_interval must be > 0")
        n_total = int(math.ceil(duration / self.dt - 1e-9))
        stride = max(1, int(round(output_interval / self.dt)))
        samples = set([0] + list(range(stride, n_total, stride)) + [n_total])
        # the first step at or after each requested time (the same rule as for the duration)
        snap_steps = {min(n_total, max(0, int(math.ceil(t / self.dt - 1e-9)))) for t in snapshot_times}
        saved = checkpoint.load() if checkpoint is not None else None
        self.snapshots = []
        self.settled_at = None
        if saved is not None:
            self.restore(saved)
            rows, times, e0, wall_before = saved["rows"], saved["times"], saved["e0"], saved["wall_time"]
            self.snapshots = saved["snapshots"]
        else:
            e0 = self.kinetic_energy_now()
            # t = 0: record without moving (statistics need block energies and v_mid)
            self.v_mid[:] = self.v
            p = self.params
            block_kernel = kernels.block_forces if p.objective_stress else kernels.block_forces_small_strain
            block_kernel(
                self.x,
                self.blocks.grad,
                self.blocks.volume,
                p.block_lambda,
                p.block_shear_modulus,
                self.f_block,
                self.w_block,
                True,
            )
            rows, times, wall_before = [self.statistics()], [0.0], 0.0
            if 0 in snap_steps:
                self.snapshots.append(self.snapshot())
        self.initial_kinetic_energy = e0
        t_start = _time.perf_counter()
        done = self.n_steps
        last_save = self.time
        for target in sorted(samples | snap_steps):
            if target <= done:
                continue
            sample = target in samples
            self.step(target - done, record_last=sample)
            done = target
            if target in snap_steps:
                self.snapshots.append(self.snapshot())
            if not sample:
                continue
            st = self.statistics()
            self._check_blowup(st, e0)
            rows.append(st)
            times.append(self.time)
            if progress is not None:
                progress(self.time, done, n_total, _time.perf_counter() - t_start)
            if settle is not None and settled(times, rows, *settle):
                self.settled_at = self.time
                break
            # checkpoint at the first output time within half an output interval of it being due
            due = checkpoint is not None and self.time - last_save >= checkpoint.interval - 0.5 * stride * self.dt
            if due and done < n_total:
                checkpoint.save(self, rows, times, e0, wall_before + _time.perf_counter() - t_start)
                last_save = self.time
        self.wall_time = wall_before + _time.perf_counter() - t_start
        hist = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        hist["time"] = np.array(times)
        hist["energy_residual"] = e0 - hist.pop("total_energy")
        return hist

    def restore(self, saved: dict) -> None:
        """The state of a :meth:`cdem.sim.checkpoint.Checkpoint.load` (a run resumed from it).
        The derived caches start afresh (every broken pair checked again, every face's rate
        computed), so that restoring into a Simulation that has already stepped is exact too."""
        for name in self.STATE:
            getattr(self, name)[...] = saved["state"][name]
        self.skip_until.fill(0.0)
        self.travel = 0.0
        self.face_live.fill(1)
        self.n_steps = int(saved["n_steps"])
        self.time = self.n_steps * self.dt

    def _check_blowup(self, st: dict, e0: float) -> None:
        total = st["total_energy"]
        bad = not all(np.isfinite(v) for v in st.values())
        if bad or not np.isfinite(self.x).all():
            raise SimulationDiverged(
                f"run diverged at t = {self.time * 1e6:.3f} us (step {self.n_steps}): the state is not finite; "
                f"lower numerics.time_step_factor (now {self.params.time_step_factor}) "
                f"or numerics.spring_stiffness_factor (now {self.params.spring_stiffness_factor})"
            )
        residual = abs(e0 - total)
        if e0 > 0 and residual > self.params.max_energy_residual * e0:
            raise SimulationDiverged(
                f"run diverged at t = {self.time * 1e6:.3f} us (step {self.n_steps}): the energy residual "
                f"{residual:.4g} J is {100 * residual / e0:.3g} % of the initial kinetic energy (limit "
                f"numerics.max_energy_residual = {self.params.max_energy_residual}); the explicit scheme is "
                f"drifting: lower the time step (now {self.dt / self.dt_critical:.3g} x the critical estimate)"
            )
        if e0 > 0 and total > self.params.blowup_energy_factor * e0:
            raise SimulationDiverged(
                f"run diverged at t = {self.time * 1e6:.3f} us (step {self.n_steps}): total energy {total:.4g} J is "
                f"{total / e0:.3g} x the initial kinetic energy (limit numerics.blowup_energy_factor = "
                f"{self.params.blowup_energy_factor}); lower numerics.time_step_factor "
                f"(now {self.params.time_step_factor})"
            )


def settled(times, rows, window: float, tolerance: float) -> bool:
    """A run has settled at its last output time when, since the output time ``window``
    before it, no spring broke (the fracture degree is unchanged, and with it the fragment
    set: fragments are a function of the broken flags) and the kinetic energy changed by at
    most ``tolerance`` of its earlier value."""
    import bisect

    t = times[-1]
    if t < window:
        return False
    i = bisect.bisect_right(times, t - window * (1.0 - 1e-9)) - 1
    then, now = rows[i], rows[-1]
    ke = then["kinetic_energy"]
    return now["fracture_degree"] == then["fracture_degree"] and abs(now["kinetic_energy"] - ke) <= tolerance * ke


def impact_simulation(
    points: np.ndarray, tets: np.ndarray, params: Parameters, velocity: float, angle: float = 0.0
) -> Simulation:
    """A sphere mesh moving toward the plane z = 0 at speed ``velocity``, ``angle`` degrees
    from the plane's normal (``scene.impact_angle``): velocity v (sin a, 0, -cos a), the
    tangential part along +x; at 0 exactly (0, 0, -v)."""
    angle = float(angle)
    if not 0.0 <= angle < 90.0:
        raise CdemError(f"scene.impact_angle = {angle!r}: must be in [0, 90) degrees from the plane's normal")
    blocks = build_blocks(points, tets)
    z_min = blocks.x0[2].min()
    if z_min < -1e-12:
        raise ValueError(f"the mesh reaches below the plane z = 0 (z_min = {z_min:.3e} m)")
    sim = Simulation(blocks, params)
    sim.v[2, :] = -float(velocity)
    if angle != 0.0:  # normal impact keeps the exact (0, 0, -v)
        a = math.radians(angle)
        sim.v[0, :] = float(velocity) * math.sin(a)
        sim.v[2, :] = -float(velocity) * math.cos(a)
    return sim

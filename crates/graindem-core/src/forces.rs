//! Contact forces of one step. Sphere pairs and sphere–wall contacts are computed in parallel,
//! each writing only its own slot; the gather then sums them per body in a fixed order, so the
//! result is bit-identical whatever the number of threads.
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};

use crate::contact::{contact_force, strain_energy, ContactHistory, ContactKinematics, MaterialPair, PairParams};
use crate::geometry::{Wall, WallHit};
use crate::integrate;
use crate::material::RollingModel;
use crate::math::*;
use crate::neighbor::NeighborList;
use crate::parallel::LoopPieces;
use crate::sphere_view::SphereView;
use crate::state::Bodies;

/// A contact of one sphere with a wall, with its history.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct WallContact {
    pub wall: u32,
    pub feature: u32,
    pub history: ContactHistory,
    #[serde(skip)]
    pub force: Vec3,
    #[serde(skip)]
    pub torque_body: Vec3,
    /// Constant rolling torque on the body (limited per body in the gather).
    #[serde(skip)]
    pub rolling: Vec3,
    #[serde(skip)]
    pub point: Vec3,
    /// The sphere's share of the contact's strain energy (J).
    #[serde(skip)]
    pub energy: f64,
}

/// What a neighbour-list entry holds this step. The gather reads this byte first and touches
/// the entry's [`PairOut`] only for spheres in contact (about half the list in a settled bed).
#[derive(Clone, Copy, Default, PartialEq, Eq)]
#[repr(u8)]
pub(crate) enum PairState {
    #[default]
    Apart,
    /// In contact; `PairOut::rolling` is the elastic rolling torque on the first sphere's body.
    Elastic,
    /// In contact; `PairOut::rolling` is a constant rolling torque per metre of lever.
    ConstantRolling,
}

/// Contact of a sphere pair: the gather forms each body's torque from the force and the point.
#[derive(Clone, Copy, Default)]
pub(crate) struct PairOut {
    /// Force on the first sphere (the second gets −force).
    force: Vec3,
    point: Vec3,
    rolling: Vec3,
    /// Strain-energy shares of the two bodies (J).
    energy_i: f64,
    energy_j: f64,
}

/// Per-entry outputs of the pair loop, in neighbour-list order; or, when the loop runs as
/// one pass ([`pair_forces_into_bodies`]), the per-body sums it made.
#[derive(Clone, Default)]
pub(crate) struct PairOutputs {
    state: Vec<PairState>,
    out: Vec<PairOut>,
    bodies: Vec<BodySums>,
}

impl PairOutputs {
    pub(crate) fn resize(&mut self, n: usize) {
        self.state.resize(n, PairState::Apart);
        self.out.resize(n, PairOut::default());
    }
}

/// What every contact computation reads.
pub(crate) struct Context<'a> {
    pub views: &'a [SphereView],
    pub table: &'a [Option<MaterialPair>],
    pub nmat: usize,
    pub dt: f64,
    pub pieces: LoopPieces,
    /// Overlap, as a fraction of the smaller radius, above which the run stops.
    pub max_overlap: f64,
}

impl Context<'_> {
    #[inline]
    fn pair(&self, a: u32, b: u32) -> &MaterialPair {
        self.table[a as usize * self.nmat + b as usize].as_ref().expect("interaction checked before the run")
    }
}

/// Sphere–sphere contacts of the Verlet list; returns true if an overlap is too deep.
#[inline(never)] // a phase of the step: kept apart so profiles show it
pub(crate) fn pair_forces(ctx: &Context, nl: &mut NeighborList, po: &mut PairOutputs) -> bool {
    // Sized here, not at the rebuild: one-pass runs never need them.
    po.resize(nl.len());
    let too_deep = AtomicBool::new(false);
    (&mut nl.history, &mut po.state, &mut po.out, &nl.owner, &nl.partner).into_par_iter().with_min_len(ctx.pieces.pairs).for_each(|(h, state, out, &i, &j)| {
        let mut deep = false;
        *state = pair_contact(ctx, h, out, i as usize, j as usize, &mut deep);
        if deep {
            too_deep.store(true, Ordering::Relaxed);
        }
    });
    too_deep.load(Ordering::Relaxed)
}

/// The pair loop as one pass on the calling thread, each pair added straight to its two bodies
/// (for a loop too short to share, or one thread): no per-entry outputs to store and gather.
/// A body's sums see the same additions in the same order as in [`gather`] (gravity, then the
/// list entries that name its spheres, in list order: those where they are the partner come
/// first, their owners being lower), so both ways give the same bits. Returns true if an
/// overlap is too deep.
#[inline(never)] // a phase of the step: kept apart so profiles show it
pub(crate) fn pair_forces_into_bodies(ctx: &Context, gravity: Vec3, mass: &[f64], body: &[u32], nl: &mut NeighborList, po: &mut PairOutputs) -> bool {
    po.bodies.clear();
    po.bodies.extend(mass.iter().map(|&m| BodySums::with_weight(gravity, m)));
    let mut deep = false;
    let NeighborList { owner, partner, history, .. } = nl;
    let mut out = PairOut::default(); // written by a touching pair, read only then
    for ((h, &i), &j) in history.iter_mut().zip(owner.iter()).zip(partner.iter()) {
        let (i, j) = (i as usize, j as usize);
        let state = pair_contact(ctx, h, &mut out, i, j, &mut deep);
        if state != PairState::Apart {
            let (a, b) = (&ctx.views[i], &ctx.views[j]);
            po.bodies[body[i] as usize].add_pair(state, &out, a.centre, a.radius, 1.0);
            po.bodies[body[j] as usize].add_pair(state, &out, b.centre, b.radius, -1.0);
        }
    }
    deep
}

/// Contact of one sphere pair, written to `out` only when they touch (otherwise the history is
/// reset: a touching pair always leaves a positive overlap in it).
#[inline]
fn pair_contact(ctx: &Context, h: &mut ContactHistory, out: &mut PairOut, i: usize, j: usize, too_deep: &mut bool) -> PairState {
    let (a, b) = (&ctx.views[i], &ctx.views[j]);
    let d = sub(a.pos, b.pos);
    let (ri, rj) = (a.radius, b.radius);
    let dist2 = norm2(d);
    let cut = ri + rj;
    if dist2 >= cut * cut {
        if h.overlap != 0.0 {
            *h = ContactHistory::default();
        }
        return PairState::Apart;
    }
    let dist = dist2.sqrt();
    let overlap = cut - dist;
    if overlap > ctx.max_overlap * ri.min(rj) {
        *too_deep = true;
    }
    let n = scale(d, 1.0 / dist);
    let c = sub(a.pos, scale(n, ri - 0.5 * overlap));
    let (rho_i, rho_j) = (sub(c, a.centre), sub(c, b.centre));
    let vi = add(a.vel, cross(a.omega, rho_i));
    let vj = add(b.vel, cross(b.omega, rho_j));
    let mp = ctx.pair(a.material, b.material);
    let p = PairParams {
        e_star: mp.e_star,
        g_star: mp.g_star,
        r_star: ri * rj / (ri + rj),
        m_star: 1.0 / (inv_mass_normal(a, rho_i, n) + inv_mass_normal(b, rho_j, n)),
        m_star_t: 1.0 / (inv_mass_tangential(a.inv_mass, a.inv_inertia, rho_i) + inv_mass_tangential(b.inv_mass, b.inv_inertia, rho_j)),
        damping: mp.damping,
        friction: mp.friction,
        rolling_friction: mp.rolling_friction,
        rolling_model: mp.rolling_model,
        rolling_damping: mp.rolling_damping,
        rolling_inertia_contact: if mp.rolling_model == RollingModel::Epsd {
            1.0 / (1.0 / inertia_about_contact(a) + 1.0 / inertia_about_contact(b))
        } else {
            0.0
        },
    };
    let k = ContactKinematics { normal: n, overlap, rel_vel: sub(vi, vj), rel_omega: sub(a.omega, b.omega) };
    let f = contact_force(&k, &p, h, ctx.dt);
    h.overlap = overlap;
    let (energy_i, energy_j) = if mp.breakable {
        let (un, ut) = strain_energy(&p, overlap, h);
        (mp.share * (un + mp.shear_fraction.0 * ut), (1.0 - mp.share) * (un + mp.shear_fraction.1 * ut))
    } else {
        (0.0, 0.0)
    };
    *out = PairOut { force: f.force, point: c, rolling: f.rolling, energy_i, energy_j };
    if f.constant_torque {
        PairState::ConstantRolling
    } else {
        PairState::Elastic
    }
}

/// 1/m + |ρ × n|²/I of a sphere's body for a unit force along the contact normal n; ρ ∥ n for a
/// single sphere, whose lever term is then zero (and skipped).
#[inline]
fn inv_mass_normal(v: &SphereView, rho: Vec3, n: Vec3) -> f64 {
    if v.single {
        v.inv_mass
    } else {
        inv_mass_at(v.inv_mass, v.inv_inertia, rho, n)
    }
}

/// I + m r² of a sphere's body about a point on the sphere's surface (EPSD rolling inertia).
#[inline]
fn inertia_about_contact(v: &SphereView) -> f64 {
    1.0 / v.inv_inertia + v.radius * v.radius / v.inv_mass
}

/// Which walls a sphere needs to test: bit w for wall w < 64 (walls beyond are always tested).
pub type WallMask = u64;

/// Sphere–wall contacts; `near[s]` masks the walls worth testing for sphere s (moving walls are
/// always tested). Returns true if an overlap is too deep.
#[inline(never)] // a phase of the step: kept apart so profiles show it
pub(crate) fn wall_forces(ctx: &Context, walls: &[Wall], time: f64, near: &[WallMask], contacts: &mut [Vec<WallContact>]) -> bool {
    let too_deep = AtomicBool::new(false);
    // Most spheres of a bed are out of every static wall's reach: they are skipped at once
    // unless a wall moves (or there are more walls than the mask holds).
    let test_all = walls.len() > 64 || walls.iter().any(|w| w.enabled && w.motion.is_moving());
    (contacts, ctx.views, near).into_par_iter().with_min_len(ctx.pieces.items).for_each_init(
        || (Vec::<u32>::new(), Vec::<WallHit>::new(), Vec::<WallContact>::new()),
        |(scratch, hits, old), (contacts, v, &near)| {
            if near == 0 && !test_all {
                contacts.clear();
                return;
            }
            // Keep last step's contacts (for their history) in a buffer reused across spheres.
            std::mem::swap(contacts, old);
            contacts.clear();
            let (c, r) = (v.pos, v.radius);
            for (wi, w) in walls.iter().enumerate() {
                let masked_out = wi < 64 && near & (1u64 << wi) == 0 && !w.motion.is_moving();
                if !w.enabled || masked_out {
                    continue;
                }
                hits.clear();
                w.hits(c, r, scratch, hits);
                for hit in hits.iter() {
                    if hit.overlap > ctx.max_overlap * r {
                        too_deep.store(true, Ordering::Relaxed);
                    }
                    let mut hist = old
                        .iter()
                        .find(|o| o.wall == wi as u32 && o.feature == hit.feature)
                        .map(|o| o.history)
                        .unwrap_or_default();
                    let mp = ctx.pair(v.material, w.material);
                    // Contact point halfway into the overlap, as for sphere pairs: the lever
                    // arm of the tangential force is R − δ/2.
                    let cp = sub(hit.point, scale(hit.normal, 0.5 * hit.overlap));
                    let rho = sub(cp, v.centre);
                    let p = PairParams {
                        e_star: mp.e_star,
                        g_star: mp.g_star,
                        r_star: r,
                        m_star: 1.0 / inv_mass_at(v.inv_mass, v.inv_inertia, rho, hit.normal),
                        m_star_t: 1.0 / inv_mass_tangential(v.inv_mass, v.inv_inertia, rho),
                        damping: mp.damping,
                        friction: mp.friction,
                        rolling_friction: mp.rolling_friction,
                        rolling_model: mp.rolling_model,
                        rolling_damping: mp.rolling_damping,
                        rolling_inertia_contact: inertia_about_contact(v),
                    };
                    let vp = add(v.vel, cross(v.omega, rho));
                    let vw = w.motion.point_velocity(w.motion.velocity_at(time), cp);
                    let k = ContactKinematics {
                        normal: hit.normal,
                        overlap: hit.overlap,
                        rel_vel: sub(vp, vw),
                        rel_omega: sub(v.omega, w.motion.omega),
                    };
                    let f = contact_force(&k, &p, &mut hist, ctx.dt);
                    hist.overlap = hit.overlap;
                    let energy = if mp.breakable {
                        let (un, ut) = strain_energy(&p, hit.overlap, &hist);
                        mp.share * (un + mp.shear_fraction.0 * ut)
                    } else {
                        0.0
                    };
                    let lever = cross(rho, f.force);
                    let (torque_body, rolling) =
                        if f.constant_torque { (lever, scale(f.rolling, r)) } else { (add(lever, f.rolling), ZERO) };
                    contacts.push(WallContact {
                        wall: wi as u32,
                        feature: hit.feature,
                        history: hist,
                        force: f.force,
                        torque_body,
                        rolling,
                        point: cp,
                        energy,
                    });
                }
            }
        },
    );
    too_deep.load(Ordering::Relaxed)
}

/// Walls each sphere can reach before the next list rebuild: static walls within r + skin/2 of
/// the positions the list was built at (a removed wall is out of reach: enabling or changing a
/// wall requests a rebuild, which recomputes the masks).
pub(crate) fn near_walls(pos: &[Vec3], radius: &[f64], walls: &[Wall], skin: f64) -> Vec<WallMask> {
    (0..pos.len())
        .into_par_iter()
        .map_init(
            || (Vec::<u32>::new(), Vec::<WallHit>::new()),
            |(scratch, hits), s| {
                let reach = radius[s] + 0.5 * skin;
                let mut mask = 0u64;
                for (wi, w) in walls.iter().enumerate().take(64).filter(|(_, w)| w.enabled) {
                    hits.clear();
                    w.hits(pos[s], reach, scratch, hits);
                    if !hits.is_empty() {
                        mask |= 1u64 << wi;
                    }
                }
                mask
            },
        )
        .collect()
}

/// Per-body sums of pair and wall contributions plus gravity, in a fixed order: gravity, the
/// list entries naming the body's spheres in list order (as partner, then as owner), then its
/// walls; `single_pass` takes the first three from [`pair_forces_into_bodies`]. Also each
/// body's strain energy (J) and the walls' loads. With `kick = Some(h)` each body then gets its
/// half kick in the same pass (one pass over the bodies fewer a step); returns true if a body's
/// state is then no longer finite. The constant rolling torques of all a body's
/// contacts are limited together so they cannot reverse its spin within the step (each alone
/// may, and with several contacts the overshoots compound into a growing oscillation).
#[allow(clippy::too_many_arguments)]
#[inline(never)] // a phase of the step: kept apart so profiles show it
pub(crate) fn gather(
    gravity: Vec3,
    dt: f64,
    kick: Option<f64>,
    items: usize,
    single_pass: bool,
    nl: &NeighborList,
    po: &PairOutputs,
    radius: &[f64],
    wc: &[Vec<WallContact>],
    b: &mut Bodies,
    absorbed: &mut Vec<f64>,
    walls: &mut [Wall],
) -> bool {
    absorbed.resize(b.len(), 0.0);
    let Bodies { force, torque, mass, pos, first, count, inertia, omega, vel, ang_mom, orient, .. } = b;
    let bodies = (force, torque, absorbed, &*mass, &*pos, &*first, &*count, &*inertia, omega, vel, ang_mom, &*orient);
    let non_finite = bodies.into_par_iter().with_min_len(items).enumerate().map(
        |(bi, (f, t, u, m, x, first, count, inertia, omega, v, l, q))| {
            let spheres = *first as usize..(*first + *count) as usize;
            let mut sum = if single_pass {
                po.bodies[bi]
            } else {
                let mut sum = BodySums::with_weight(gravity, *m);
                // The body's spheres as partners: one run of slots, ascending (see the rebuild).
                for &k in &nl.rslot[nl.rstart[spheres.start] as usize..nl.rstart[spheres.end] as usize] {
                    let lever = radius[nl.partner[k as usize] as usize];
                    sum.add_pair(po.state[k as usize], &po.out[k as usize], *x, lever, -1.0);
                }
                for s in spheres.clone() {
                    let own = nl.start[s] as usize..nl.start[s + 1] as usize;
                    for (state, o) in po.state[own.clone()].iter().zip(&po.out[own]) {
                        sum.add_pair(*state, o, *x, radius[s], 1.0);
                    }
                }
                sum
            };
            for s in spheres {
                for c in &wc[s] {
                    sum.force = add(sum.force, c.force);
                    sum.torque = add(sum.torque, c.torque_body);
                    sum.rolling = add(sum.rolling, c.rolling);
                    sum.energy += c.energy;
                }
            }
            let BodySums { force: fs, torque: mut ts, rolling: roll, energy: us } = sum;
            let roll_mag = norm(roll);
            if roll_mag > 0.0 {
                let brake = min3(*inertia) * norm(*omega) / dt;
                ts = add(ts, scale(roll, roll_mag.min(brake) / roll_mag));
            }
            *f = fs;
            *t = ts;
            *u = us;
            match kick {
                Some(h) => {
                    integrate::kick_body(v, l, omega, fs, ts, *m, *inertia, *q, h);
                    !(is_finite(*x) && is_finite(*v) && is_finite(*omega))
                }
                None => false,
            }
        },
    )
    .reduce(|| false, |a, c| a || c);
    for w in walls.iter_mut() {
        w.force = ZERO;
        w.torque = ZERO;
    }
    for contacts in wc {
        for c in contacts {
            let w = &mut walls[c.wall as usize];
            let on_wall = scale(c.force, -1.0);
            w.force = add(w.force, on_wall);
            w.torque = add(w.torque, cross(sub(c.point, w.motion.pivot_world()), on_wall));
        }
    }
    non_finite
}

/// What the gather adds up for one body.
#[derive(Clone, Copy)]
pub(crate) struct BodySums {
    force: Vec3,
    torque: Vec3,
    /// Constant rolling torques, limited together at the end.
    rolling: Vec3,
    energy: f64,
}

impl BodySums {
    /// The start of every body's sums: its weight.
    #[inline]
    fn with_weight(gravity: Vec3, mass: f64) -> Self {
        BodySums { force: scale(gravity, mass), torque: ZERO, rolling: ZERO, energy: 0.0 }
    }

    /// A pair-list entry, seen from its first sphere (side = 1) or its second (−1; the force and
    /// elastic torque reverse, exactly); x is the body's centre, lever its sphere's radius.
    #[inline]
    fn add_pair(&mut self, state: PairState, o: &PairOut, x: Vec3, lever: f64, side: f64) {
        if state == PairState::Apart {
            return;
        }
        let f = scale(o.force, side);
        self.force = add(self.force, f);
        self.torque = add(self.torque, cross(sub(o.point, x), f));
        if state == PairState::ConstantRolling {
            axpy(&mut self.rolling, side * lever, o.rolling);
        } else {
            axpy(&mut self.torque, side, o.rolling);
        }
        self.energy += if side > 0.0 { o.energy_i } else { o.energy_j };
    }
}

/// 1/m + |ρ × d|²/I of a body (smallest principal moment I) for a unit force along d at lever ρ.
#[inline]
fn inv_mass_at(inv_m: f64, inv_i: f64, rho: Vec3, d: Vec3) -> f64 {
    inv_m + norm2(cross(rho, d)) * inv_i
}

/// The same for a force in the tangent plane: the lever is then perpendicular, |ρ|²/I.
#[inline]
fn inv_mass_tangential(inv_m: f64, inv_i: f64, rho: Vec3) -> f64 {
    inv_m + norm2(rho) * inv_i
}

#[inline]
pub(crate) fn min3(v: Vec3) -> f64 {
    v[0].min(v[1]).min(v[2])
}

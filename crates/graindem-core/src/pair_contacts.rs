//! Contacts of the sphere pairs of the neighbour list: which pairs touch, and their forces.
//!
//! Pairs whose law fits the lanes (Hertz–Mindlin with constant or no rolling torque and no
//! strain energy to track: what the calibration tests run) are computed [`WIDTH`] at a time
//! with vector instructions; the others one by one. Both go through the same generic code
//! ([`touch`] and the contact laws over [`Real`]), so a pair gets the same bits either way
//! (tested), and the grouping into lanes cannot change a result.
use std::array::from_fn;

use crate::contact::hertz_mindlin::normal_tangential;
use crate::contact::rolling::constant_torque;
use crate::contact::{contact_force, has_history, strain_energy, ContactHistory, ContactKinematics, HertzMindlin, MaterialPair, PairHistory, PairParams};
use crate::forces::Context;
use crate::lanes::{lane_of, lanes, vec_lanes, LaneMask, Lanes, Real, WIDTH};
use crate::material::RollingModel;
use crate::math::*;
use crate::pair_filter::sort_entries;
use crate::sphere_view::SphereView;

/// Whether a pair touches this step, and how its rolling torque is to be read.
#[derive(Clone, Copy, Default, PartialEq, Eq, Debug)]
#[repr(u8)]
pub(crate) enum PairState {
    #[default]
    Apart,
    /// In contact; `PairOut::rolling` is the elastic rolling torque on the first sphere's body.
    Elastic,
    /// In contact; `PairOut::rolling` is a constant rolling torque per metre of lever.
    ConstantRolling,
}

impl PairState {
    /// A touching pair's state, by whether its rolling torque is the constant one.
    fn touching(constant_torque: bool) -> Self {
        if constant_torque {
            PairState::ConstantRolling
        } else {
            PairState::Elastic
        }
    }
}

/// Contact of a sphere pair; each body's torque is formed from the force and the point when
/// the pair is added to it ([`crate::forces::contact_forces`]).
#[derive(Clone, Copy, Default, PartialEq, Debug)]
pub(crate) struct PairOut {
    /// Force on the first sphere (the second gets −force).
    pub force: Vec3,
    pub point: Vec3,
    pub rolling: Vec3,
    /// Strain-energy shares of the two bodies (J).
    pub energy_i: f64,
    pub energy_j: f64,
}

/// What a contact reads of one sphere and its body: one sphere's values, or one per lane.
struct Side<T: Real> {
    pos: [T; 3],
    radius: T,
    centre: [T; 3],
    inv_mass: T,
    vel: [T; 3],
    inv_inertia: T,
    omega: [T; 3],
    single: T::Mask,
}

impl Side<f64> {
    #[inline(always)]
    fn of(v: &SphereView) -> Self {
        Side { pos: v.pos, radius: v.radius, centre: v.centre, inv_mass: v.inv_mass, vel: v.vel, inv_inertia: v.inv_inertia, omega: v.omega, single: v.single }
    }
}

impl Side<Lanes> {
    /// One sphere a lane. With `SINGLE` every sphere is a body of its own: its centre of mass
    /// is the sphere's centre (the same number, see [`crate::sphere_view::world_position`]),
    /// and the lever terms that [`inv_mass_normal`] leaves out for it fold away.
    #[inline(always)]
    fn gather<const SINGLE: bool>(v: [&SphereView; WIDTH]) -> Self {
        let pos = vec_lanes(|l| v[l].pos);
        Side {
            pos,
            radius: lanes(|l| v[l].radius),
            centre: if SINGLE { pos } else { vec_lanes(|l| v[l].centre) },
            inv_mass: lanes(|l| v[l].inv_mass),
            vel: vec_lanes(|l| v[l].vel),
            inv_inertia: lanes(|l| v[l].inv_inertia),
            omega: vec_lanes(|l| v[l].omega),
            single: LaneMask(if SINGLE { [true; WIDTH] } else { from_fn(|l| v[l].single) }),
        }
    }
}

/// Geometry of a touching pair: kinematics, contact point, effective radius and masses.
struct Touch<T: Real> {
    k: ContactKinematics<T>,
    point: [T; 3],
    r_star: T,
    m_star: T,
    m_star_t: T,
    too_deep: T::Mask,
}

/// The contact point sits halfway into the overlap; `max_overlap` (a fraction of the smaller
/// radius) flags an overlap too deep to go on.
#[inline(always)]
fn touch<T: Real>(a: &Side<T>, b: &Side<T>, max_overlap: f64) -> Touch<T> {
    let d = sub(a.pos, b.pos);
    let (ri, rj) = (a.radius, b.radius);
    let dist = norm2(d).sqrt();
    let overlap = ri + rj - dist;
    let n = scale(d, T::splat(1.0) / dist);
    let point = sub(a.pos, scale(n, ri - T::splat(0.5) * overlap));
    let (rho_i, rho_j) = (sub(point, a.centre), sub(point, b.centre));
    let vi = add(a.vel, cross(a.omega, rho_i));
    let vj = add(b.vel, cross(b.omega, rho_j));
    Touch {
        k: ContactKinematics { normal: n, overlap, rel_vel: sub(vi, vj), rel_omega: sub(a.omega, b.omega) },
        point,
        r_star: ri * rj / (ri + rj),
        m_star: T::splat(1.0) / (inv_mass_normal(a, rho_i, n) + inv_mass_normal(b, rho_j, n)),
        m_star_t: T::splat(1.0) / (inv_mass_tangential(a.inv_mass, a.inv_inertia, rho_i) + inv_mass_tangential(b.inv_mass, b.inv_inertia, rho_j)),
        too_deep: overlap.gt(T::splat(max_overlap) * ri.min(rj)),
    }
}

/// 1/m + |ρ × n|²/I of a sphere's body for a unit force along the contact normal n; ρ ∥ n for a
/// single sphere, whose lever term is then zero (and left out).
#[inline(always)]
fn inv_mass_normal<T: Real>(s: &Side<T>, rho: [T; 3], n: [T; 3]) -> T {
    T::select(s.single, s.inv_mass, inv_mass_at(s.inv_mass, s.inv_inertia, rho, n))
}

/// 1/m + |ρ × d|²/I of a body (smallest principal moment I) for a unit force along d at lever ρ.
#[inline(always)]
pub(crate) fn inv_mass_at<T: Real>(inv_m: T, inv_i: T, rho: [T; 3], d: [T; 3]) -> T {
    inv_m + norm2(cross(rho, d)) * inv_i
}

/// The same for a force in the tangent plane: the lever is then perpendicular, |ρ|²/I.
#[inline(always)]
pub(crate) fn inv_mass_tangential<T: Real>(inv_m: T, inv_i: T, rho: [T; 3]) -> T {
    inv_m + norm2(rho) * inv_i
}

/// I + m r² of a sphere's body about a point on the sphere's surface (EPSD rolling inertia).
#[inline]
pub(crate) fn inertia_about_contact(v: &SphereView) -> f64 {
    1.0 / v.inv_inertia + v.radius * v.radius / v.inv_mass
}

/// Contact of one touching pair under any law, written to `out`.
fn pair_contact(ctx: &Context, h: &mut ContactHistory, out: &mut PairOut, a: &SphereView, b: &SphereView, too_deep: &mut bool) -> PairState {
    let t = touch(&Side::of(a), &Side::of(b), ctx.max_overlap);
    *too_deep |= t.too_deep;
    let mp = ctx.pair(a.material, b.material);
    let p = pair_params(mp, t.r_star, t.m_star, t.m_star_t, || 1.0 / (1.0 / inertia_about_contact(a) + 1.0 / inertia_about_contact(b)));
    let f = contact_force(&t.k, &p, h, ctx.dt);
    let (energy_i, energy_j) = if mp.breakable {
        let (un, ut) = strain_energy(&p, t.k.overlap, h);
        (mp.share * (un + mp.shear_fraction.0 * ut), (1.0 - mp.share) * (un + mp.shear_fraction.1 * ut))
    } else {
        (0.0, 0.0)
    };
    *out = PairOut { force: f.force, point: t.point, rolling: f.rolling, energy_i, energy_j };
    PairState::touching(f.constant_torque)
}

/// The histories of a run of list entries: each entry's [`PairHistory`] and, while the list
/// keeps them, its rolling torque (`rolling` is empty otherwise).
pub(crate) struct Histories<'a> {
    pub pair: &'a mut [PairHistory],
    pub rolling: &'a mut [Vec3],
}

impl Histories<'_> {
    /// Entries `range` of these.
    pub(crate) fn run(&mut self, range: std::ops::Range<usize>) -> Histories<'_> {
        let rolling = if self.rolling.is_empty() { &mut [] } else { &mut self.rolling[range.clone()] };
        Histories { pair: &mut self.pair[range], rolling }
    }

    /// Entry e's whole history, as the contact laws read it.
    #[inline]
    pub(crate) fn get(&self, e: usize) -> ContactHistory {
        ContactHistory::of_pair(self.pair[e], self.rolling.get(e).copied().unwrap_or(ZERO))
    }

    #[inline]
    pub(crate) fn set(&mut self, e: usize, h: &ContactHistory) {
        self.pair[e] = h.pair_part();
        if let Some(r) = self.rolling.get_mut(e) {
            *r = h.rolling;
        }
    }

    /// Whether entry e has a history ([`has_history`]).
    #[inline(always)]
    pub(crate) fn has_history(&self, e: usize) -> bool {
        has_history(&self.pair[e], self.rolling.get(e))
    }
}

/// The law of a material pair at a contact's effective radius and masses, for
/// [`contact_force`]; the rolling inertia about the contact (`inertia`) is worked out only for
/// the elastic rolling spring, the one law that reads it.
#[inline(always)]
pub(crate) fn pair_params(mp: &MaterialPair, r_star: f64, m_star: f64, m_star_t: f64, inertia: impl FnOnce() -> f64) -> PairParams {
    PairParams {
        hm: HertzMindlin { e_star: mp.e_star, g_star: mp.g_star, r_star, m_star, m_star_t, damping: mp.damping, friction: mp.friction },
        rolling_friction: mp.rolling_friction,
        rolling_model: mp.rolling_model,
        rolling_damping: mp.rolling_damping,
        rolling_inertia_contact: if mp.rolling_model == RollingModel::Epsd { inertia() } else { 0.0 },
    }
}

/// What one vector of pairs gives: per lane, the contact and the history to store.
struct LaneContacts {
    force: [Lanes; 3],
    point: [Lanes; 3],
    rolling: [Lanes; 3],
    tangential: [Lanes; 3],
    too_deep: LaneMask,
    state: [PairState; WIDTH],
}

/// [`WIDTH`] touching pairs whose law fits the lanes (see [`MaterialPair::fits_lanes`]), side
/// by side; `tangential` holds their stored tangential displacements.
#[inline(always)]
fn lane_contacts<const SINGLE: bool, const ONE_LAW: bool>(ctx: &Context, a: [&SphereView; WIDTH], b: [&SphereView; WIDTH], tangential: [Vec3; WIDTH]) -> LaneContacts {
    let t = touch(&Side::gather::<SINGLE>(a), &Side::gather::<SINGLE>(b), ctx.max_overlap);
    // One law for all: its numbers are read once, not once a lane. Looked up by the first
    // lane's pair, not once before the loop: five lanes of it held through the loop took
    // registers the pairs need (spilled, 9 % more instructions).
    let mp: [&MaterialPair; WIDTH] = if ONE_LAW { [ctx.pair(a[0].material, b[0].material); WIDTH] } else { from_fn(|l| ctx.pair(a[l].material, b[l].material)) };
    let hm = HertzMindlin {
        e_star: lanes(|l| mp[l].e_star),
        g_star: lanes(|l| mp[l].g_star),
        r_star: t.r_star,
        m_star: t.m_star,
        m_star_t: t.m_star_t,
        damping: lanes(|l| mp[l].damping),
        friction: lanes(|l| mp[l].friction),
    };
    let mut xi = vec_lanes(|l| tangential[l]);
    let nt = normal_tangential(&t.k, &hm, &mut xi, ctx.dt);
    let rolling = constant_torque(&t.k, lanes(|l| mp[l].rolling_friction), nt.normal_force);
    let state = from_fn(|l| PairState::touching(mp[l].rolling_model == RollingModel::Cdt));
    LaneContacts { force: nt.force, point: t.point, rolling, tangential: xi, too_deep: t.too_deep, state }
}

/// Most list entries in one run handed to [`Touching::compute`]: the loop's scratch then
/// stays in the first-level cache.
pub(crate) const RUN: usize = 512;
const _: () = assert!(RUN.is_power_of_two(), "the filter masks indices with RUN - 1");

/// The touching pairs of a run of list entries, in list order, with their contacts.
#[derive(Clone)]
pub(crate) struct Touching {
    /// The first `count` slots of the arrays hold this run's touching pairs.
    count: usize,
    /// The touching pairs' entries, as indices into the run. A run's length is known to the
    /// compiler, so the filter's writes need no bounds checks.
    entry: Box<[u32; RUN]>,
    state: Box<[PairState; RUN]>,
    out: Vec<PairOut>,
    /// Positions in `entry` of the pairs left to the lanes.
    queued: Vec<u32>,
    /// Entries of the pairs apart this step.
    parted: Box<[u32; RUN]>,
}

impl Default for Touching {
    fn default() -> Self {
        Touching {
            count: 0,
            entry: Box::new([0; RUN]),
            state: Box::new([PairState::Apart; RUN]),
            out: vec![PairOut::default(); RUN],
            queued: Vec::with_capacity(RUN),
            parted: Box::new([0; RUN]),
        }
    }
}

impl Touching {
    /// This run's touching pairs: entry (an index into the run), state and contact.
    pub(crate) fn pairs(&self) -> impl Iterator<Item = (usize, PairState, &PairOut)> {
        let n = self.count;
        self.entry[..n].iter().zip(&self.state[..n]).zip(&self.out[..n]).map(|((&e, &s), o)| (e as usize, s, o))
    }

    /// Finds the touching pairs of one run of the list (`owner`, `partner`, `history` of the
    /// same entries) and computes their contacts; pairs apart get their history reset (those
    /// with one: [`Histories::has_history`]). Entries whose partner is at or
    /// past `limit` are left alone (computed elsewhere). True if an overlap is too deep.
    #[inline(never)] // once per run: kept apart from the pass's loop over the pairs, so profiles show it
    pub(crate) fn compute(&mut self, ctx: &Context, mut history: Histories, owner: &[u32], partner: &[u32], limit: u32) -> bool {
        assert!(history.pair.len() == owner.len(), "a history for every entry");
        let (n, m) = sort_entries(ctx.views, owner, partner, limit, &mut self.entry, &mut self.parted);
        self.count = n;
        if history.rolling.is_empty() {
            // Stored whether or not there was one: cheaper than testing three components
            // for the many pairs that have none (their cache lines are written anyway, by
            // the touching pairs beside them).
            for &e in &self.parted[..m] {
                history.pair[e as usize] = PairHistory::default();
            }
        } else {
            for &e in &self.parted[..m] {
                if history.has_history(e as usize) {
                    history.set(e as usize, &ContactHistory::default());
                }
            }
        }
        self.queued.clear();
        let mut too_deep = false;
        if ctx.all_fit_lanes {
            self.queued.extend(0..n as u32);
        } else {
            for (t, &e) in self.entry[..n].iter().enumerate() {
                let e = e as usize;
                let (a, b) = (&ctx.views[owner[e] as usize], &ctx.views[partner[e] as usize]);
                if ctx.pair(a.material, b.material).fits_lanes() {
                    self.queued.push(t as u32);
                } else {
                    let mut h = history.get(e);
                    self.state[t] = pair_contact(ctx, &mut h, &mut self.out[t], a, b, &mut too_deep);
                    history.set(e, &h);
                }
            }
        }
        self.compute_queued(ctx, history.pair, owner, partner) || too_deep
    }

    /// The queued pairs, on AVX2 where the CPU has it (the same operations, so the same bits).
    /// Its own function rather than [`crate::lanes::on_avx2`]: inlined into the filter, that
    /// cost 8 instructions a sphere-step (10 000 spheres). Built apart for beds of single
    /// spheres ([`Context::all_single`]), which need no centres of mass, and of one material
    /// ([`Context::one_material`]), whose pairs have one law.
    fn compute_queued(&mut self, ctx: &Context, history: &mut [PairHistory], owner: &[u32], partner: &[u32]) -> bool {
        macro_rules! built_for {
            ($f:ident) => {
                match (ctx.all_single, ctx.one_material) {
                    (true, true) => self.$f::<true, true>(ctx, history, owner, partner),
                    (true, false) => self.$f::<true, false>(ctx, history, owner, partner),
                    (false, true) => self.$f::<false, true>(ctx, history, owner, partner),
                    (false, false) => self.$f::<false, false>(ctx, history, owner, partner),
                }
            };
        }
        #[cfg(target_arch = "x86_64")]
        if crate::lanes::use_avx2() {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { built_for!(compute_queued_avx2) };
        }
        built_for!(compute_queued_lanes)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn compute_queued_avx2<const SINGLE: bool, const ONE_LAW: bool>(&mut self, ctx: &Context, history: &mut [PairHistory], owner: &[u32], partner: &[u32]) -> bool {
        self.compute_queued_lanes::<SINGLE, ONE_LAW>(ctx, history, owner, partner)
    }

    #[inline(always)]
    fn compute_queued_lanes<const SINGLE: bool, const ONE_LAW: bool>(&mut self, ctx: &Context, history: &mut [PairHistory], owner: &[u32], partner: &[u32]) -> bool {
        // Said once, so that an entry is checked against one length, not three.
        assert!(owner.len() == history.len() && partner.len() == history.len(), "an owner, a partner and a history for every entry");
        let mut too_deep = false;
        for chunk in self.queued.chunks(WIDTH) {
            // A short last chunk repeats its last pair in the spare lanes; their results are dropped.
            // Places in the run are below RUN: masked, they need no bound checks.
            let t: [usize; WIDTH] = from_fn(|l| chunk[l.min(chunk.len() - 1)] as usize & (RUN - 1));
            let e: [usize; WIDTH] = from_fn(|l| self.entry[t[l]] as usize);
            let a = from_fn(|l| &ctx.views[owner[e[l]] as usize]);
            let b = from_fn(|l| &ctx.views[partner[e[l]] as usize]);
            let c = lane_contacts::<SINGLE, ONE_LAW>(ctx, a, b, from_fn(|l| history[e[l]].tangential));
            for l in 0..chunk.len() {
                let h = &mut history[e[l]];
                h.tangential = lane_of(c.tangential, l);
                self.state[t[l]] = c.state[l];
                self.out[t[l]] = PairOut { force: lane_of(c.force, l), point: lane_of(c.point, l), rolling: lane_of(c.rolling, l), energy_i: 0.0, energy_j: 0.0 };
                too_deep |= c.too_deep.0[l];
            }
        }
        too_deep
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::{Interaction, Material};
    use crate::parallel::LoopPieces;

    /// Varied numbers in (0, 1) from the engine's counter-based generator.
    struct Numbers(u64);
    impl Numbers {
        fn next(&mut self) -> f64 {
            self.0 += 1;
            crate::breakage::rng::uniform(7, 0, 0, self.0)
        }
        fn vec(&mut self, scale: f64) -> Vec3 {
            [(self.next() - 0.5) * scale, (self.next() - 0.5) * scale, (self.next() - 0.5) * scale]
        }
    }

    /// Pairs of touching spheres of every kind the lanes meet: single spheres and clump members
    /// (with `clumps`), sticking and sliding, with and without stored tangential displacement,
    /// spinning or not.
    fn touching_pairs(count: usize, clumps: bool) -> (Vec<SphereView>, Vec<PairHistory>) {
        let mut g = Numbers(0);
        let mut views = Vec::new();
        let mut history = Vec::new();
        for k in 0..count {
            let (ri, rj) = (1e-3 + 2e-3 * g.next(), 1e-3 + 2e-3 * g.next());
            let normal = normalized(g.vec(1.0));
            let gap = (ri + rj) * (1.0 - 0.02 * g.next()); // overlaps up to 2 % of the radii
            let pos = g.vec(0.1);
            for (p, r, clump) in [(pos, ri, clumps && k % 3 == 0), (sub(pos, scale(normal, gap)), rj, clumps && k % 5 == 0)] {
                views.push(SphereView {
                    pos: p,
                    radius: r,
                    centre: if clump { add(p, g.vec(2.0 * r)) } else { p },
                    inv_mass: 1.0 / (1e-5 + 1e-4 * g.next()),
                    vel: g.vec(if k % 4 == 0 { 10.0 } else { 0.2 }),
                    inv_inertia: 1.0 / (1e-10 + 1e-9 * g.next()),
                    omega: if k % 7 == 0 { ZERO } else { g.vec(50.0) },
                    material: 0,
                    single: !clump,
                });
            }
            let tangential = if k % 2 == 0 { ZERO } else { g.vec(if k % 6 == 1 { 1e-3 } else { 1e-6 }) };
            history.push(PairHistory { tangential });
        }
        (views, history)
    }

    #[test]
    fn lanes_give_the_bits_of_one_pair_at_a_time() {
        let wheat = Material::new("wheat", 1300.0, 6.484e7, 0.42).unwrap();
        let it = Interaction::new(0.405, 0.322, 0.039, RollingModel::Cdt, 0.0).unwrap();
        let table = vec![Some(MaterialPair::new(&wheat, &wheat, &it))];
        assert!(table[0].unwrap().fits_lanes());
        let count = 4 * WIDTH + 3; // a short last vector too
        let owner: Vec<u32> = (0..count as u32).map(|k| 2 * k).collect();
        let partner: Vec<u32> = (0..count as u32).map(|k| 2 * k + 1).collect();
        // Every build of the lanes: clumps or single spheres only, a law a lane or one for all.
        for (clumps, all_single, one_material) in [(true, false, false), (true, false, true), (false, true, false), (false, true, true)] {
            let (views, history) = touching_pairs(count, clumps);
            let ctx = |all_fit_lanes| Context { views: &views, table: &table, nmat: 1, dt: 1e-6, pieces: LoopPieces::default(), max_overlap: 0.5, all_fit_lanes, all_single, one_material, any_breakable: false, kick: None };

            // One at a time: the path of pairs whose law does not fit the lanes.
            let mut one = history.clone();
            let mut expected = Vec::new();
            for k in 0..count {
                let (a, b) = (&views[owner[k] as usize], &views[partner[k] as usize]);
                let mut out = PairOut::default();
                let mut deep = false;
                let mut h = ContactHistory::of_pair(one[k], ZERO);
                let state = pair_contact(&ctx(true), &mut h, &mut out, a, b, &mut deep);
                one[k] = h.pair_part();
                assert!(!deep);
                expected.push((k, state, out));
            }
            let sliding = (0..count).filter(|&k| norm(one[k].tangential) < norm(history[k].tangential)).count();
            assert!(sliding > 0 && sliding < count, "both sticking and sliding pairs are covered ({sliding} slide)");

            let pairs = |t: &Touching| t.pairs().map(|(e, s, o)| (e, s, *o)).collect::<Vec<_>>();
            let mut lanes = history.clone();
            let mut t = Touching::default();
            assert!(!t.compute(&ctx(true), Histories { pair: &mut lanes, rolling: &mut [] }, &owner, &partner, u32::MAX));
            assert_eq!(pairs(&t), expected, "clumps {clumps}, one material {one_material}");
            assert_eq!(lanes, one);
            // Sorted pair by pair (as when some law in the table does not fit): the same.
            let mut sorted = history.clone();
            assert!(!t.compute(&ctx(false), Histories { pair: &mut sorted, rolling: &mut [] }, &owner, &partner, u32::MAX));
            assert_eq!(pairs(&t), expected);
            assert_eq!(sorted, one);
            // The portable build of the lanes (no AVX2), on the same queue: the same.
            let mut portable = history.clone();
            crate::lanes::PORTABLE.store(true, std::sync::atomic::Ordering::SeqCst);
            let deep = t.compute_queued(&ctx(true), &mut portable, &owner, &partner);
            crate::lanes::PORTABLE.store(false, std::sync::atomic::Ordering::SeqCst);
            assert!(!deep);
            assert_eq!(pairs(&t), expected);
            assert_eq!(portable, one);
        }
    }

    #[test]
    fn pairs_apart_lose_their_history_with_and_without_rolling_torques() {
        let wheat = Material::new("wheat", 1300.0, 6.484e7, 0.42).unwrap();
        let spring = Interaction::new(0.405, 0.322, 0.039, RollingModel::Epsd, 0.3).unwrap();
        let table = vec![Some(MaterialPair::new(&wheat, &wheat, &spring))];
        // Three pairs of spheres 1 mm apart: one with a tangential displacement, one with only
        // an elastic rolling torque (it has rolled without sliding), one with no history.
        let (mut views, _) = touching_pairs(3, true);
        for k in 0..3 {
            views[2 * k + 1].pos = add(views[2 * k].pos, [views[2 * k].radius + views[2 * k + 1].radius + 1e-3, 0.0, 0.0]);
        }
        let mut pair = vec![PairHistory { tangential: [1e-6, 0.0, -2e-7] }, PairHistory::default(), PairHistory::default()];
        let mut rolling = vec![[0.0, 1e-7, 0.0], [3e-8, 0.0, 1e-8], ZERO];
        fn context<'a>(views: &'a [SphereView], table: &'a [Option<MaterialPair>]) -> Context<'a> {
            Context { views, table, nmat: 1, dt: 1e-6, pieces: LoopPieces::default(), max_overlap: 0.5, all_fit_lanes: false, all_single: false, one_material: false, any_breakable: false, kick: None }
        }
        let mut t = Touching::default();
        assert!(!t.compute(&context(&views, &table), Histories { pair: &mut pair, rolling: &mut rolling }, &[0, 2, 4], &[1, 3, 5], u32::MAX));
        assert_eq!(t.pairs().count(), 0);
        assert_eq!(pair, vec![PairHistory::default(); 3]);
        assert_eq!(rolling, vec![ZERO; 3]);
        // A list that keeps no rolling torques (no law has the spring): the same reset, and
        // a pair still touching keeps its history.
        let mut pair = vec![PairHistory { tangential: [1e-6, 0.0, -2e-7] }, PairHistory { tangential: [0.0, -3e-7, 0.0] }, PairHistory::default()];
        views[3].pos = add(views[2].pos, [0.99 * (views[2].radius + views[3].radius), 0.0, 0.0]);
        assert!(!t.compute(&context(&views, &table), Histories { pair: &mut pair, rolling: &mut [] }, &[0, 2, 4], &[1, 3, 5], u32::MAX));
        assert_eq!(t.pairs().map(|(e, _, _)| e).collect::<Vec<_>>(), vec![1]);
        assert_eq!(pair[0], PairHistory::default());
        assert_ne!(pair[1], PairHistory::default());
        assert_eq!(pair[2], PairHistory::default());
    }
}

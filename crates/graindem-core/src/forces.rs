//! Contact forces of one step. Sphere pairs are added to their bodies in list order by parts
//! of the list in parallel; each part also computes its own spheres' wall contacts and then
//! finishes its bodies (walls added in a fixed order, second half kick): `contact_forces`.
//! Every sum is formed in an order that does not depend on the threads: bit-identical results
//! whatever their number.

use std::time::{Duration, Instant};

use crossbeam_utils::CachePadded;

use crate::contact::{MaterialPair, PairHistory};
use crate::pair_contacts::{Histories, PairOut, PairState, Touching, RUN};
use crate::integrate;
use crate::lanes::on_avx2;
use crate::math::*;
use crate::neighbor::NeighborList;
use crate::parallel::{split_mut, IntoParts, LoopPieces, PerPart, Team};
use crate::part_balance::PartBalance;
use crate::sphere_view::SphereView;
use crate::state::Bodies;
use crate::wall_contacts::{part_walls, SphereWallContacts, WallOutput, WallScratch, WallStep};

/// The contact pass's per-body constant rolling torques and the scratch of its parts, kept
/// from step to step for their capacity.
#[derive(Clone, Default)]
pub(crate) struct ContactScratch {
    /// Each body's constant rolling torques, summed apart from its other torques (see
    /// [`PartSums::finish`]).
    rolling: Vec<Vec3>,
    /// Per share of the crossing entries (see [`contact_forces`]), its touching ones in list order.
    /// Each share's and each part's records are on cache lines of their own: threads write them
    /// in their inner loops, and sharing a line with the next part's cost the two-thread pass
    /// ~6 % (measured).
    crossing: Vec<CachePadded<CrossingShare>>,
    /// Scratch of each part, for its pairs and its spheres' walls.
    touching: Vec<CachePadded<Touching>>,
    walls: Vec<CachePadded<WallScratch>>,
    /// Where the parts are cut, and what they took.
    balance: PartBalance,
}

impl ContactScratch {
    /// The parts' wall scratch of the last pass, in part order (their loads for
    /// [`crate::wall_contacts::wall_loads`]).
    pub(crate) fn walls(&self) -> impl Iterator<Item = &WallScratch> {
        self.walls.iter().map(|w| &**w)
    }

    /// The parts' times, for tests that move the cuts.
    #[cfg(test)]
    pub(crate) fn balance_mut(&mut self) -> &mut PartBalance {
        &mut self.balance
    }
}

/// One share of the crossing entries: its touching ones in list order, and its entries as a
/// run of their own, for the lanes of [`Touching::compute`] (a share of the 10 000-sphere bed's
/// holds ~550 entries, half of them touching: one pair at a time, they cost the calling thread
/// 141 000 instructions a step more on two threads).
#[derive(Clone, Default)]
struct CrossingShare {
    records: Vec<Crossing>,
    owner: Vec<u32>,
    partner: Vec<u32>,
    pair: Vec<PairHistory>,
    rolling: Vec<Vec3>,
}

/// A touching pair whose partner lies in a later part of the pair loop, computed first.
#[derive(Clone, Copy)]
struct Crossing {
    entry: u32,
    state: PairState,
    out: PairOut,
}

/// What every contact computation reads.
pub(crate) struct Context<'a> {
    pub views: &'a [SphereView],
    pub table: &'a [Option<MaterialPair>],
    pub nmat: usize,
    /// Every material pair's law fits the pair loop's lanes ([`MaterialPair::fits_lanes`]).
    pub all_fit_lanes: bool,
    /// Every body is a single sphere.
    pub all_single: bool,
    /// Every body is of one material: every sphere pair has one law.
    pub one_material: bool,
    /// Some material pair is breakable: contacts carry strain energy (else all of it is zero).
    pub any_breakable: bool,
    pub dt: f64,
    pub pieces: LoopPieces,
    /// Overlap, as a fraction of the smaller radius, above which the run stops.
    pub max_overlap: f64,
    /// The bodies' second half kick h, once their forces are known (none outside a step).
    pub kick: Option<f64>,
}

impl Context<'_> {
    #[inline]
    pub(crate) fn pair(&self, a: u32, b: u32) -> &MaterialPair {
        self.table[a as usize * self.nmat + b as usize].as_ref().expect("interaction checked before the run")
    }
}

/// Sphere–sphere contacts of the Verlet list, each added straight to its two bodies' force,
/// torque and strain energy (which start with the body's weight), in list order; no per-pair
/// records are stored except for the few pairs that cross between parts.
///
/// Threads share the loop as parts: runs of whole bodies with about equal shares of the work,
/// as the parts last measured it ([`PartBalance`]).
/// An entry whose partner lies in a later part (a crossing entry) is computed first, the
/// threads taking equal shares of them, and the touching ones stored. Each part then starts its
/// bodies' sums with the crossing entries of earlier parts that name them (in list order they
/// come first: their owners are lower) and walks its own entries in list order, its crossing
/// ones among them. Every body so sees the same additions in the same order however many parts
/// there are: the result is bit-identical whatever the number of threads.
///
/// Each part also computes the wall contacts of its spheres first (`ws`, into `wall_contacts`)
/// and, its bodies' sums then being complete, finishes its bodies ([`PartSums::finish`]: walls
/// added to their force, torque and strain energy (J, into `absorbed`), and with `ctx.kick`
/// their second half kick): the whole contact computation of a step in one parallel region.
/// Returns whether an overlap is too deep and whether a body's state is no longer finite.
#[allow(clippy::too_many_arguments)]
#[inline(never)] // a phase of the step: kept apart so profiles show it
pub(crate) fn contact_forces(
    team: &Team,
    ctx: &Context,
    bodies: &mut Bodies,
    absorbed: &mut Vec<f64>,
    body: &[u32],
    nl: &mut NeighborList,
    sc: &mut ContactScratch,
    ws: &WallStep,
    wall_contacts: &mut [SphereWallContacts],
) -> (bool, bool) {
    let (n, len) = (body.len(), nl.len());
    // Up to one part a thread, as many as the list has `pieces.pairs` entries or there are
    // `pieces.items` spheres; a sphere's work to start with is its list entries and itself
    // (it also has its walls).
    let parts = team.size().min((len / ctx.pieces.pairs.max(1)).max(n / ctx.pieces.items.max(1))).max(1);
    let cuts = sc.balance.cuts(nl.builds, team.size(), parts, n, |s| nl.start[s] as usize + s, body, &bodies.first);
    let parts = cuts.len() - 1;
    if parts > 1 {
        nl.make_crossing(cuts);
    }
    let NeighborList { owner, partner, history, rolling, start, crossing: crossing_entries, .. } = nl;
    let entry_cuts: PerPart<usize> = cuts.iter().map(|&s| start[s] as usize).collect();
    let body_cuts: PerPart<usize> = cuts.iter().map(|&s| if s < body.len() { body[s] as usize } else { bodies.len() }).collect();
    absorbed.resize(bodies.len(), 0.0);
    let Bodies { force, torque, mass, first, count, inertia, omega, vel, ang_mom, orient, .. } = bodies;
    // What the parts read, as slices the closures hold themselves (see [`crate::sphere_view::refresh`]).
    let (owner, partner, mass, first, count, inertia, orient) = (&owner[..], &partner[..], &mass[..], &first[..], &count[..], &inertia[..], &orient[..]);
    // Each part starts its bodies' sums ([`PartSums::start`]) itself: no serial pass over them.
    sc.rolling.resize(mass.len(), ZERO);
    sc.touching.resize_with(parts, Default::default);
    sc.walls.resize_with(parts, Default::default);
    // The crossing entries in equal shares, one per part (whatever part owns them), each share
    // with the run of histories from its first entry to the next share's.
    let shares = if parts > 1 { parts } else { 0 };
    let share_start = |c: usize| c * crossing_entries.len() / shares;
    let share_of = |c: usize| &crossing_entries[share_start(c)..share_start(c + 1)];
    // An empty share's run of histories is empty: it starts where the next share's does.
    let share_cuts: PerPart<usize> =
        (0..=shares).map(|c| if c == 0 { 0 } else { crossing_entries.get(share_start(c)).map_or(history.len(), |&e| e as usize) }).collect();
    sc.crossing.resize_with(shares, Default::default);
    sc.crossing.iter_mut().for_each(|c| c.records.clear()); // a last step's are stale
    let mut too_deep = false;
    if shares > 0 {
        too_deep |= team
            .map((split_histories(history, rolling, &share_cuts), &mut sc.crossing, &mut sc.touching).into_parts(), |c, (h, share, touching)| {
                let (share, base) = (&mut **share, share_cuts[c]);
                let at = |e: u32| e as usize - base; // an entry's place in the share's histories
                let mut too_deep = false;
                for run in share_of(c).chunks(RUN) {
                    share.owner.clear();
                    share.owner.extend(run.iter().map(|&e| owner[e as usize]));
                    share.partner.clear();
                    share.partner.extend(run.iter().map(|&e| partner[e as usize]));
                    share.pair.clear();
                    share.pair.extend(run.iter().map(|&e| h.pair[at(e)]));
                    share.rolling.clear();
                    if !h.rolling.is_empty() {
                        share.rolling.extend(run.iter().map(|&e| h.rolling[at(e)]));
                    }
                    too_deep |= touching.compute(ctx, Histories { pair: &mut share.pair, rolling: &mut share.rolling }, &share.owner, &share.partner, u32::MAX);
                    share.records.extend(touching.pairs().map(|(t, state, &out)| Crossing { entry: run[t], state, out }));
                    for (t, &e) in run.iter().enumerate() {
                        h.pair[at(e)] = share.pair[t];
                        if let Some(r) = h.rolling.get_mut(at(e)) {
                            *r = share.rolling[t];
                        }
                    }
                }
                too_deep
            })
            .contains(&true);
    }
    let crossing = &sc.crossing;
    let pairs = (split_histories(history, rolling, &entry_cuts), &mut sc.touching);
    let walls = (split_mut(wall_contacts, cuts), &mut sc.walls);
    let (f, t, r, u) = (split_mut(force, &body_cuts), split_mut(torque, &body_cuts), split_mut(&mut sc.rolling, &body_cuts), split_mut(absorbed, &body_cuts));
    let (v, l, w) = (split_mut(vel, &body_cuts), split_mut(ang_mom, &body_cuts), split_mut(omega, &body_cuts));
    let timed = parts > 1; // one part has nothing to balance
    let done = team
        .map((pairs, walls, (f, t, r, u), (v, l, w)).into_parts(), move |p, ((mut h, t), (wc, scratch), (force, torque, rolling, energy), (vel, ang_mom, omega))| on_avx2(#[inline(always)] || {
            let started = timed.then(Instant::now);
            let (entries, limit, b0) = (entry_cuts[p]..entry_cuts[p + 1], cuts[p + 1] as u32, body_cuts[p]);
            let mut sums = PartSums { force, torque, rolling, energy, track_energy: ctx.any_breakable, b0, views: ctx.views, body };
            sums.check_lengths();
            for k in 0..sums.force.len() {
                sums.start(k);
            }
            let mut too_deep = false;
            too_deep |= part_walls(ctx, ws, cuts[p], wc, scratch);
            // First the crossing entries of earlier parts that name this part's spheres, in list
            // order: with one part, too, they come before any of the part's own entries.
            let mut crossing = crossing.iter().flat_map(|c| c.records.iter()).peekable();
            let spheres = cuts[p] as u32..limit;
            while let Some(c) = crossing.next_if(|c| (c.entry as usize) < entries.start) {
                let j = partner[c.entry as usize];
                if spheres.contains(&j) {
                    sums.add_pair(c.state, &c.out, j, -1.0);
                }
            }
            // Then the part's own entries in list order, its crossing ones among them.
            // The next of them is held apart, so that a pair tests one option and one number.
            let mut own = crossing.take_while(|c| (c.entry as usize) < entries.end);
            let mut next = own.next();
            for lo in (0..entries.len()).step_by(RUN) {
                let local = lo..(lo + RUN).min(entries.len());
                let base = entries.start + lo;
                let (owner_run, partner_run) = (&owner[base..base + local.len()], &partner[base..base + local.len()]);
                too_deep |= t.compute(ctx, h.run(local), owner_run, partner_run, limit);
                for (e, state, o) in t.pairs() {
                    while let Some(c) = next.filter(|c| (c.entry as usize) < base + e) {
                        sums.add_pair(c.state, &c.out, owner[c.entry as usize], 1.0);
                        next = own.next();
                    }
                    sums.add_pair(state, o, owner_run[e], 1.0);
                    sums.add_pair(state, o, partner_run[e], -1.0);
                }
            }
            for c in next.into_iter().chain(own) {
                sums.add_pair(c.state, &c.out, owner[c.entry as usize], 1.0);
            }
            // The part's bodies now have all their pairs: finish them.
            let nb = sums.force.len();
            let (first, count, inertia, mass, orient) = (&first[b0..b0 + nb], &count[b0..b0 + nb], &inertia[b0..b0 + nb], &mass[b0..b0 + nb], &orient[b0..b0 + nb]);
            let (vel, ang_mom, omega) = (&mut vel[..nb], &mut ang_mom[..nb], &mut omega[..nb]);
            let (mut probe, mut outputs) = (ZERO, 0);
            for k in 0..nb {
                let walls = scratch.outputs_before((first[k] + count[k]) as usize, &mut outputs);
                let (fs, ts) = sums.finish(k, walls, inertia[k], omega[k], ctx.dt);
                if let Some(h) = ctx.kick {
                    integrate::kick_body(&mut vel[k], &mut ang_mom[k], &mut omega[k], fs, ts, mass[k], inertia[k], orient[k], h);
                    // Positions were tested as the spheres moved ([`crate::sphere_view::refresh`]).
                    probe = add(probe, add(finite_probe(vel[k]), finite_probe(omega[k])));
                }
            }
            (too_deep, probe != ZERO, started.map_or(Duration::ZERO, |t| t.elapsed()))
        }));
    sc.balance.add(done.iter().map(|d| d.2));
    let (deep, non_finite) = done.iter().fold((false, false), |a, b| (a.0 || b.0, a.1 || b.1));
    (too_deep || deep, non_finite)
}

/// The list's histories cut at the entry offsets `cuts`, as [`split_mut`] cuts one array (the
/// rolling torques only while the list keeps them).
fn split_histories<'a>(pair: &'a mut [PairHistory], rolling: &'a mut [Vec3], cuts: &[usize]) -> PerPart<Histories<'a>> {
    let pairs = split_mut(pair, cuts);
    if rolling.is_empty() {
        return pairs.into_iter().map(|pair| Histories { pair, rolling: &mut [] }).collect();
    }
    pairs.into_iter().zip(split_mut(rolling, cuts)).map(|(pair, rolling)| Histories { pair, rolling }).collect()
}

/// What the contact pass adds up for the bodies of one part (index k within it), in a fixed
/// order: gravity, the pairs as [`contact_forces`] meets them, then the body's walls
/// ([`PartSums::finish`]). Summed straight into the bodies' force, torque and strain-energy
/// arrays: no per-body record beside them (it cost 80 B a body).
struct PartSums<'a> {
    force: &'a mut [Vec3],
    torque: &'a mut [Vec3],
    /// Constant rolling torques, limited together at the end.
    rolling: &'a mut [Vec3],
    energy: &'a mut [f64],
    /// Whether any contact has strain energy to add (it is zero for every unbreakable pair).
    track_energy: bool,
    /// The part's first body, and what a pair's sphere tells of its body.
    b0: usize,
    views: &'a [SphereView],
    body: &'a [u32],
}

impl PartSums<'_> {
    /// The sums come one per body, and every sphere has a view: said once, so that a pair's
    /// additions test one index against one length each (the bound checks of the other arrays
    /// cost ~6 instructions a pair).
    #[inline(always)]
    fn check_lengths(&self) {
        let n = self.force.len();
        assert!(self.torque.len() == n && self.rolling.len() == n && self.energy.len() == n, "one sum of each kind a body");
        assert!(self.body.len() == self.views.len(), "a view for every sphere");
    }

    /// The start of a body's rolling and energy sums; its force and torque start from its
    /// weight and zero in the refresh ([`crate::sphere_view::refresh`]), where the pass that
    /// reads them for the kick has their lines in the cache.
    #[inline]
    fn start(&mut self, k: usize) {
        (self.rolling[k], self.energy[k]) = (ZERO, 0.0);
    }

    /// Body k's force and torque with what its spheres' wall contacts give it (`walls`) added (its strain
    /// energy too). The constant rolling torques of all a body's contacts are limited together
    /// so they cannot reverse its spin (`omega`, smallest principal moment of `inertia`) within
    /// the step dt (each alone may, and with several contacts the overshoots compound into a
    /// growing oscillation).
    #[inline(always)]
    fn finish(&mut self, k: usize, walls: &[WallOutput], inertia: Vec3, omega: Vec3, dt: f64) -> (Vec3, Vec3) {
        let (force, torque, rolling, energy) = (&mut self.force[k], &mut self.torque[k], &mut self.rolling[k], &mut self.energy[k]);
        for c in walls {
            *force = add(*force, c.force);
            *torque = add(*torque, c.torque_body);
            *rolling = add(*rolling, c.rolling);
            *energy += c.energy;
        }
        let roll_mag = norm(*rolling);
        if roll_mag > 0.0 {
            let brake = min3(inertia) * norm(omega) / dt;
            *torque = add(*torque, scale(*rolling, roll_mag.min(brake) / roll_mag));
        }
        (*force, *torque)
    }

    /// A pair-list entry, seen from one of its spheres (of this part's bodies): the entry's
    /// first (side = 1) or its second (−1; the force and elastic torque reverse, exactly).
    #[inline(always)]
    fn add_pair(&mut self, state: PairState, o: &PairOut, sphere: u32, side: f64) {
        if state == PairState::Apart {
            return;
        }
        let v = &self.views[sphere as usize];
        let (k, x, lever) = (self.body[sphere as usize] as usize - self.b0, v.centre, v.radius);
        let f = scale(o.force, side);
        self.force[k] = add(self.force[k], f);
        let torque = &mut self.torque[k];
        *torque = add(*torque, cross(sub(o.point, x), f));
        if state == PairState::ConstantRolling {
            axpy(&mut self.rolling[k], side * lever, o.rolling);
        } else {
            axpy(torque, side, o.rolling);
        }
        if self.track_energy {
            self.energy[k] += if side > 0.0 { o.energy_i } else { o.energy_j };
        }
    }
}

/// x − x per component: zero where x is finite, NaN where it is infinite or NaN. Summed over
/// many vectors, the sum is zero exactly when every one of them is finite, with no branch
/// (three tests a vector, short-circuited, cost a part ~35 instructions a body).
#[inline(always)]
fn finite_probe(x: Vec3) -> Vec3 {
    sub(x, x)
}

#[inline]
pub(crate) fn min3(v: Vec3) -> f64 {
    v[0].min(v[1]).min(v[2])
}

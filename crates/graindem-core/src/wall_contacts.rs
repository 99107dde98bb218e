//! Contacts of the spheres with the walls: which walls a sphere can reach, one sphere's wall
//! contacts with their histories, and the loads they put on the walls. Each sphere writes only
//! its own contacts, so the pair loop's parts compute those of their own spheres
//! ([`crate::forces::contact_forces`]).
use std::array::from_fn;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thin_vec::ThinVec;

use crate::contact::{contact_force, strain_energy, ContactHistory, ContactKinematics};
use crate::forces::Context;
use crate::geometry::{MeshScratch, Wall, WallHit, WallShape};
use crate::math::*;
use crate::pair_contacts::{inertia_about_contact, inv_mass_at, inv_mass_tangential, pair_params};
use crate::sphere_view::SphereView;

/// A contact of one sphere with a wall: which wall and feature, and its history.
///
/// One cache line of its own: each sphere's contacts are a heap block of their own, rewritten
/// every step by the thread whose part holds the sphere, and as a run goes on the blocks of
/// spheres in different parts come to sit side by side. Sharing lines, the two threads wrote
/// the same ones (a settled grain bed's two-thread run 15 % slower where the two cores were far
/// apart, measured with the blocks shuffled). What a step makes of the contact for its body is
/// kept apart, in the part's own scratch ([`WallOutput`]), so the line holds no more than this.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[repr(align(64))]
pub struct WallContact {
    pub wall: u32,
    pub feature: u32,
    pub history: ContactHistory,
}

const _: () = assert!(std::mem::size_of::<WallContact>() == 64, "a wall contact is one cache line");

/// What one wall contact gives its sphere's body this step, in the part's scratch in sphere
/// order: force, torque and strain energy ([`crate::forces`] adds them to the body).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct WallOutput {
    pub sphere: u32,
    pub force: Vec3,
    pub torque_body: Vec3,
    /// Constant rolling torque on the body (limited per body with its others, [`crate::forces`]).
    pub rolling: Vec3,
    /// The sphere's share of the contact's strain energy (J).
    pub energy: f64,
}

/// One sphere's wall contacts. Most spheres of a bed touch no wall: a thin vector is one
/// pointer (8 of a vector's 24 bytes a sphere), its length and capacity kept with its items.
pub type SphereWallContacts = ThinVec<WallContact>;

/// Which walls a sphere needs to test: bit w for wall w < 64 (walls beyond are always tested).
pub type WallMask = u64;

/// Which static walls each sphere can reach until the next list rebuild ([`near_walls`]).
#[derive(Clone, Default)]
pub(crate) struct NearWalls {
    /// Per sphere.
    pub mask: Vec<WallMask>,
    /// The spheres whose mask is not zero, ascending: most spheres of a bed reach no wall, and
    /// a pass that skipped them one by one spent ~13 instructions a sphere-step on them (a bed
    /// of 10 000 spheres in a box).
    pub spheres: Vec<u32>,
    /// No sphere outside `spheres` holds a wall contact, so a pass may leave them out: true
    /// after a pass over every sphere that tested only the walls in reach. A pass that tests
    /// every sphere against a moving wall, or new masks, make it false.
    pub swept: bool,
}

/// The walls of one step, and which of them each sphere needs to test.
pub(crate) struct WallStep<'a> {
    pub walls: &'a [Wall],
    /// Per sphere (moving walls are always tested).
    pub near: &'a [WallMask],
    /// Most spheres of a bed are out of every static wall's reach: they are skipped at once
    /// unless a wall moves (or there are more walls than the mask holds).
    pub test_all: bool,
    /// The spheres to visit, when not all of them (see [`NearWalls::swept`]).
    visit: Option<&'a [u32]>,
    /// The enabled walls that move, of the first 64: tested by every sphere.
    moving: WallMask,
    /// The walls there are, of the first 64 (a mask may have every bit set: a restored
    /// checkpoint's before its first list build).
    present: WallMask,
    /// Per wall, read once a step rather than at every sphere and contact.
    now: Vec<WallNow>,
}

/// What a step reads of a wall's motion.
struct WallNow {
    /// Displaced from its rest placement ([`Wall::is_displaced`]).
    displaced: bool,
    /// Translational velocity at the step's time.
    velocity: Vec3,
    /// Bounds (lower, upper) within which a whole sphere touches none of the wall: most spheres
    /// in reach of a box touch none of its faces (a bed of grains: 644 of 1 090 a step), and
    /// this turns them away before the wall's own search.
    clear: Option<[Vec3; 2]>,
    /// The point the wall's loads turn about ([`crate::geometry::Motion::pivot_world`]).
    pivot: Vec3,
}

impl WallNow {
    fn of(w: &Wall, time: f64) -> Self {
        let displaced = w.is_displaced();
        let clear = match &w.shape {
            // A box's faces reach a sphere only within its radius of a closed face's plane
            // ([`crate::geometry::BoxInside::hits`]); an open face bounds nothing.
            WallShape::Box(b) if !displaced => Some([
                from_fn(|a| if b.open[2 * a] { f64::NEG_INFINITY } else { b.lo[a] }),
                from_fn(|a| if b.open[2 * a + 1] { f64::INFINITY } else { b.hi[a] }),
            ]),
            _ => None,
        };
        WallNow { displaced, velocity: w.motion.velocity_at(time), clear, pivot: w.motion.pivot_world() }
    }

    /// Whether a sphere at `c` of radius `r` surely touches none of the wall.
    #[inline(always)]
    fn clear_of(&self, c: Vec3, r: f64) -> bool {
        self.clear.is_some_and(|[lo, hi]| (0..3).all(|a| c[a] - r >= lo[a] && c[a] + r <= hi[a]))
    }
}

impl<'a> WallStep<'a> {
    pub(crate) fn new(walls: &'a [Wall], time: f64, near: &'a NearWalls) -> Self {
        let now: Vec<WallNow> = walls.iter().map(|w| WallNow::of(w, time)).collect();
        let moving = walls.iter().take(64).enumerate().filter(|(_, w)| w.enabled && w.motion.is_moving()).fold(0, |m, (wi, _)| m | 1 << wi);
        let test_all = walls.len() > 64 || moving != 0;
        let visit = (near.swept && !test_all).then_some(&near.spheres[..]);
        let present = if walls.len() >= 64 { WallMask::MAX } else { (1 << walls.len()) - 1 };
        WallStep { walls, near: &near.mask, test_all, visit, moving, present, now }
    }

    /// Whether this pass leaves every sphere outside [`NearWalls::spheres`] without wall
    /// contacts, so that the next one may skip them.
    pub(crate) fn sweeps(&self) -> bool {
        !self.test_all
    }
}

/// Buffers one thread reuses from step to step.
#[derive(Clone, Default)]
pub(crate) struct WallScratch {
    mesh: MeshScratch,
    hits: Vec<WallHit>,
    /// One sphere's wall contacts of this step, before they replace its last step's.
    fresh: Vec<WallContact>,
    /// The loads this thread's spheres put on the walls this step, for [`wall_loads`].
    loads: PartLoads,
    /// What its spheres' wall contacts give their bodies this step, in sphere order.
    outputs: Vec<WallOutput>,
}

impl WallScratch {
    /// This step's outputs from where the last call's ended (`from`, moved on) up to sphere
    /// `end`: a body's, asked for body by body.
    #[inline]
    pub(crate) fn outputs_before(&self, end: usize, from: &mut usize) -> &[WallOutput] {
        let start = *from;
        *from += self.outputs[start..].iter().take_while(|o| (o.sphere as usize) < end).count();
        &self.outputs[start..*from]
    }
}

/// Spheres whose loads on a wall are summed together before they join the wall's total: runs
/// of consecutive spheres fixed by their indices, not by where the threads' parts are cut, so
/// the totals are the same bits on any number of threads.
const LOAD_CHUNK: usize = 64;

/// Loads on one wall from one chunk of spheres: the reaction and its torque about the wall's
/// pivot, of one contact or summed over the chunk's contacts in sphere order.
#[derive(Clone, Copy, Debug, PartialEq)]
struct WallLoad {
    chunk: u32,
    wall: u32,
    force: Vec3,
    torque: Vec3,
}

/// Adds a load on wall `wall` to that wall's record among `sums`; false if it has none.
#[inline]
fn add_to_its_wall(sums: &mut [WallLoad], wall: u32, force: Vec3, torque: Vec3) -> bool {
    let Some(r) = sums.iter_mut().find(|r| r.wall == wall) else { return false };
    (r.force, r.torque) = (add(r.force, force), add(r.torque, torque));
    true
}

/// A part's loads on the walls, in sphere order: for each chunk wholly within the part each
/// wall's sum, for a chunk it shares with another part each load. The caller reads these few
/// sums, not a load for every contact: it used to, and the other thread then fetched those
/// lines back to write the next step's (its grain bed's two-thread step 7 % slower where the
/// two cores were far apart, 2.8 % where they were close; measured).
#[derive(Clone, Default)]
struct PartLoads {
    records: Vec<WallLoad>,
    /// The part's spheres, and all the spheres there are.
    spheres: std::ops::Range<usize>,
    total: usize,
    /// The chunk of the last load, where its records begin, and whether it lies wholly within
    /// the part (its loads are then summed here).
    chunk: usize,
    chunk_start: usize,
    within: bool,
}

impl PartLoads {
    fn start(&mut self, spheres: std::ops::Range<usize>, total: usize) {
        self.records.clear();
        (self.spheres, self.total, self.chunk) = (spheres, total, usize::MAX);
    }

    /// Adds sphere s's load on wall `wall`; the spheres come in ascending order.
    #[inline]
    fn add(&mut self, s: usize, wall: u32, force: Vec3, torque: Vec3) {
        let chunk = s / LOAD_CHUNK;
        if chunk != self.chunk {
            let (first, end) = (chunk * LOAD_CHUNK, ((chunk + 1) * LOAD_CHUNK).min(self.total));
            (self.chunk, self.chunk_start, self.within) = (chunk, self.records.len(), first >= self.spheres.start && end <= self.spheres.end);
        }
        if !(self.within && add_to_its_wall(&mut self.records[self.chunk_start..], wall, force, torque)) {
            self.records.push(WallLoad { chunk: chunk as u32, wall, force, torque });
        }
    }
}

/// The wall contacts of a part's spheres, from sphere `s0` on, replacing their last step's in
/// `contacts` (one per sphere), each computed where it is found, one at a time. (The lanes'
/// law, four contacts at a time, saved what the contacts' copies to and from the lanes spent:
/// a bed of grains took 583 instructions a sphere-step that way, 581 this way, in the same
/// time.) Returns true if an overlap is too deep.
///
/// Where no sphere out of reach of the walls holds a contact ([`NearWalls::swept`]), only the
/// spheres in reach are visited: the others would find none.
pub(crate) fn part_walls(ctx: &Context, ws: &WallStep, s0: usize, contacts: &mut [SphereWallContacts], scratch: &mut WallScratch) -> bool {
    // One loop for both ways, so that the sphere's search stays inlined in it.
    let near = ws.visit.map(|near| &near[near.partition_point(|&s| (s as usize) < s0)..near.partition_point(|&s| (s as usize) < s0 + contacts.len())]);
    let visits = near.map_or(contacts.len(), <[u32]>::len);
    let WallScratch { mesh, hits, fresh, loads, outputs } = scratch;
    loads.start(s0..s0 + contacts.len(), ctx.views.len());
    outputs.clear();
    let mut too_deep = false;
    for n in 0..visits {
        let k = near.map_or(n, |near| near[n] as usize - s0);
        fresh.clear();
        too_deep |= find_wall_contacts(ctx, ws, s0 + k, &contacts[k], mesh, hits, fresh, loads, outputs);
        replace_contacts(&mut contacts[k], fresh);
    }
    too_deep
}

/// A sphere's contacts `last` replaced by `fresh`: in place when as many (most steps), else
/// with room for just as many (most spheres at a wall touch one; a vector's first growth
/// would make room for four). None or one, the commonest, are copied without a call to
/// `memcpy` (a call for every sphere in reach, 19 instructions each on a bed of grains).
#[inline(always)]
fn replace_contacts(last: &mut SphereWallContacts, fresh: &[WallContact]) {
    if last.len() == fresh.len() {
        match (&mut last[..], fresh) {
            ([], []) => {}
            ([l], [f]) => *l = *f,
            (l, f) => l.copy_from_slice(f),
        }
    } else {
        last.clear();
        if last.capacity() < fresh.len() {
            last.reserve_exact(fresh.len());
        }
        last.extend_from_slice(fresh);
    }
}

/// The wall contacts of sphere `s` (`last`: its contacts of the last step, read for their
/// histories), appended to `fresh`, and their loads on the walls to `loads`. Returns true if
/// an overlap is too deep.
#[allow(clippy::too_many_arguments)]
#[inline]
fn find_wall_contacts(ctx: &Context, ws: &WallStep, s: usize, last: &SphereWallContacts, mesh: &mut MeshScratch, hits: &mut Vec<WallHit>, fresh: &mut Vec<WallContact>, loads: &mut PartLoads, outputs: &mut Vec<WallOutput>) -> bool {
    let near = ws.near[s];
    if near == 0 && !ws.test_all {
        return false;
    }
    let v = &ctx.views[s];
    let mut too_deep = false;
    // The walls in reach and the moving ones, in order: by the mask's bits (walls past its
    // 64: all of them).
    let tested = (near | ws.moving) & ws.present;
    if ws.walls.len() <= 64 {
        let mut todo = tested;
        while todo != 0 {
            let wi = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            too_deep |= wall_contacts_of(ctx, ws, wi, s, v, last, mesh, hits, fresh, loads, outputs);
        }
    } else {
        for wi in (0..ws.walls.len()).filter(|&wi| wi >= 64 || tested & (1 << wi) != 0) {
            too_deep |= wall_contacts_of(ctx, ws, wi, s, v, last, mesh, hits, fresh, loads, outputs);
        }
    }
    too_deep
}

/// [`find_wall_contacts`] with wall `wi`, for sphere s (view `v`).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn wall_contacts_of(ctx: &Context, ws: &WallStep, wi: usize, s: usize, v: &SphereView, last: &SphereWallContacts, mesh: &mut MeshScratch, hits: &mut Vec<WallHit>, fresh: &mut Vec<WallContact>, loads: &mut PartLoads, outputs: &mut Vec<WallOutput>) -> bool {
    let w = &ws.walls[wi];
    if !w.enabled {
        return false;
    }
    let (c, r) = (v.pos, v.radius);
    if ws.now[wi].clear_of(c, r) {
        return false;
    }
    let mut too_deep = false;
    hits.clear();
    w.hits_placed(c, r, ws.now[wi].displaced, mesh, hits);
    for hit in hits.iter() {
        too_deep |= hit.overlap > ctx.max_overlap * r;
        let mut history = last.iter().find(|o| o.wall == wi as u32 && o.feature == hit.feature).map(|o| o.history).unwrap_or_default();
        let mp = ctx.pair(v.material, w.material);
        // Contact point halfway into the overlap, as for sphere pairs: the lever arm of the
        // tangential force is R − δ/2.
        let point = sub(hit.point, scale(hit.normal, 0.5 * hit.overlap));
        let rho = sub(point, v.centre);
        let m_star = 1.0 / inv_mass_at(v.inv_mass, v.inv_inertia, rho, hit.normal);
        let m_star_t = 1.0 / inv_mass_tangential(v.inv_mass, v.inv_inertia, rho);
        let vp = add(v.vel, cross(v.omega, rho));
        let vw = w.motion.point_velocity(ws.now[wi].velocity, point);
        let kin = ContactKinematics { normal: hit.normal, overlap: hit.overlap, rel_vel: sub(vp, vw), rel_omega: sub(v.omega, w.motion.omega) };
        let p = pair_params(mp, r, m_star, m_star_t, || inertia_about_contact(v));
        let f = contact_force(&kin, &p, &mut history, ctx.dt);
        let energy = if mp.breakable {
            let (un, ut) = strain_energy(&p, hit.overlap, &history);
            mp.share * (un + mp.shear_fraction.0 * ut)
        } else {
            0.0
        };
        history.overlap = hit.overlap;
        let lever = cross(rho, f.force);
        let (torque_body, rolling) = if f.constant_torque { (lever, scale(f.rolling, r)) } else { (add(lever, f.rolling), ZERO) };
        fresh.push(WallContact { wall: wi as u32, feature: hit.feature, history });
        outputs.push(WallOutput { sphere: s as u32, force: f.force, torque_body, rolling, energy });
        let on_wall = scale(f.force, -1.0);
        loads.add(s, wi as u32, on_wall, cross(sub(point, ws.now[wi].pivot), on_wall));
    }
    too_deep
}

/// The walls' loads from the parts' `scratch`, in part order: each wall's load is the sum, in
/// chunk order, of its chunks' sums, each a sum in sphere order (see [`LOAD_CHUNK`]). A part
/// hands over the sums of its own chunks and the loads of those it shares, which are summed
/// here: the same additions in the same order whatever the parts.
pub(crate) fn wall_loads<'a>(walls: &mut [Wall], scratch: impl IntoIterator<Item = &'a WallScratch>) {
    for w in walls.iter_mut() {
        w.force = ZERO;
        w.torque = ZERO;
    }
    let mut records = scratch.into_iter().flat_map(|s| &s.loads.records).peekable();
    // A chunk's walls: a few, kept inline (no allocation between the step's loops).
    let mut chunk_sums: smallvec::SmallVec<[WallLoad; 4]> = smallvec::SmallVec::new();
    while let Some(&first) = records.next() {
        chunk_sums.clear();
        chunk_sums.push(first);
        while let Some(r) = records.next_if(|r| r.chunk == first.chunk) {
            if !add_to_its_wall(&mut chunk_sums, r.wall, r.force, r.torque) {
                chunk_sums.push(*r);
            }
        }
        for c in &chunk_sums {
            let w = &mut walls[c.wall as usize];
            (w.force, w.torque) = (add(w.force, c.force), add(w.torque, c.torque));
        }
    }
}

/// Walls each sphere can reach before the next list rebuild: static walls within r + skin/2 of
/// the positions the list was built at (a removed wall is out of reach: enabling or changing a
/// wall requests a rebuild, which recomputes the masks).
pub(crate) fn near_walls(pos: &[Vec3], radius: &[f64], walls: &[Wall], skin: f64) -> NearWalls {
    let mask: Vec<WallMask> = (0..pos.len())
        .into_par_iter()
        .map_init(|| (MeshScratch::default(), Vec::<WallHit>::new()), |(scratch, hits), s| walls_in_reach(pos[s], radius[s] + 0.5 * skin, walls, scratch, hits))
        .collect();
    NearWalls::of(mask)
}

/// The mask of the enabled walls of the first 64 within `reach` of `pos`.
fn walls_in_reach(pos: Vec3, reach: f64, walls: &[Wall], scratch: &mut MeshScratch, hits: &mut Vec<WallHit>) -> WallMask {
    let mut mask = 0;
    for (wi, w) in walls.iter().enumerate().take(64).filter(|(_, w)| w.enabled) {
        hits.clear();
        w.hits(pos, reach, scratch, hits);
        if !hits.is_empty() {
            mask |= 1 << wi;
        }
    }
    mask
}

impl NearWalls {
    /// The masks `mask`, not yet swept.
    pub(crate) fn of(mask: Vec<WallMask>) -> Self {
        let spheres = (0..mask.len() as u32).filter(|&s| mask[s as usize] != 0).collect();
        NearWalls { mask, spheres, swept: false }
    }

    /// The masks of the spheres `moved` anew, at their list reference positions `pos` (see
    /// [`crate::neighbor::NeighborList::update`]); the others' kept.
    pub(crate) fn update(&mut self, moved: &[u32], pos: &[Vec3], radius: &[f64], walls: &[Wall], skin: f64) {
        let (mut scratch, mut hits) = (MeshScratch::default(), Vec::new());
        let mut mask = std::mem::take(&mut self.mask);
        for &s in moved {
            let s = s as usize;
            mask[s] = walls_in_reach(pos[s], radius[s] + 0.5 * skin, walls, &mut scratch, &mut hits);
        }
        *self = NearWalls::of(mask);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::MaterialPair;
    use crate::geometry::{BoxInside, Plane, WallShape};
    use crate::material::{Interaction, Material, RollingModel};
    use crate::parallel::LoopPieces;

    /// Spheres in the corner of a box standing on a plane, touching one to three of its faces
    /// and the plane: single ones and clump members, slow and fast, spinning or not.
    fn spheres_at_walls() -> Vec<SphereView> {
        (0..13)
            .map(|k| {
                let (r, f) = (1e-3 + 1e-4 * k as f64, k as f64);
                let depth = 1e-6 * (1.0 + (k % 4) as f64); // into each face it reaches
                let pos = [r - depth, if k % 2 == 0 { r - depth } else { 5e-3 }, if k % 3 == 0 { 0.01 } else { r - depth }];
                SphereView {
                    pos,
                    radius: r,
                    centre: if k % 3 == 1 { add(pos, [2e-4, -1e-4, 3e-4]) } else { pos },
                    inv_mass: 1.0 / (2e-5 + 1e-6 * f),
                    vel: [0.3 * (f - 6.0) / 6.0, if k % 5 == 0 { 2.0 } else { -0.05 }, -0.01 * f],
                    inv_inertia: 1.0 / (1e-11 * (1.0 + 0.1 * f)),
                    omega: if k % 4 == 0 { ZERO } else { [30.0 - f, 5.0 * f, -20.0] },
                    material: 0,
                    single: k % 3 != 1,
                }
            })
            .collect()
    }

    #[test]
    fn a_breakable_law_gives_the_same_wall_contacts_with_their_strain_energy() {
        let wheat = Material::new("wheat", 1300.0, 6.484e7, 0.42).unwrap();
        let steel = Material::new("steel", 7800.0, 8e10, 0.3).unwrap();
        let it = Interaction::new(0.5, 0.3, 0.05, RollingModel::Cdt, 0.0).unwrap();
        let plain = MaterialPair::new(&wheat, &steel, &it);
        // The same law, its strain energy tracked: the same forces, histories and loads.
        let breakable = MaterialPair { breakable: true, ..plain };
        let mut walls = vec![
            Wall::new(WallShape::Box(BoxInside { lo: ZERO, hi: [0.02, 0.02, 0.05], open: [false; 6] }), 1),
            Wall::new(WallShape::Plane(Plane { point: [0.0, 0.0, 1e-6], normal: [0.0, 0.0, 1.0] }), 1),
        ];
        walls[1].motion.omega = [0.0, 0.0, 3.0]; // a turning plate
        let views = spheres_at_walls();
        let near = NearWalls::of(vec![WallMask::MAX; views.len()]);
        let run = |mp: MaterialPair| {
            let table = vec![None, Some(mp), Some(mp), None];
            let ctx = Context { views: &views, table: &table, nmat: 2, dt: 1e-6, pieces: LoopPieces::default(), max_overlap: 0.5, all_fit_lanes: false, all_single: false, one_material: false, any_breakable: mp.breakable, kick: None };
            let ws = WallStep::new(&walls, 0.0, &near);
            let (mut contacts, mut scratch) = (vec![SphereWallContacts::new(); views.len()], WallScratch::default());
            // Two steps: the second reads the histories of the first.
            let mut steps = Vec::new();
            for _ in 0..2 {
                assert!(!part_walls(&ctx, &ws, 0, &mut contacts, &mut scratch));
                let loads: Vec<(u32, Vec3, Vec3)> = scratch.loads.records.iter().map(|l| (l.wall, l.force, l.torque)).collect();
                steps.push((contacts.clone(), scratch.outputs.clone(), loads));
            }
            steps
        };
        type Step = (Vec<SphereWallContacts>, Vec<WallOutput>, Vec<(u32, Vec3, Vec3)>);
        let without_energy = |steps: &[Step]| {
            steps
                .iter()
                .map(|(c, out, loads)| {
                    let contacts = c.iter().flatten().map(|c| (c.wall, c.feature, c.history)).collect::<Vec<_>>();
                    (contacts, out.iter().map(|o| (o.sphere, o.force, o.torque_body, o.rolling)).collect::<Vec<_>>(), loads.clone())
                })
                .collect::<Vec<_>>()
        };
        let (plain_steps, breakable_steps) = (run(plain), run(breakable));
        assert_eq!(without_energy(&plain_steps), without_energy(&breakable_steps));
        let (contacts, outputs, _) = &without_energy(&breakable_steps)[1];
        assert!(contacts.len() > 2 * views.len() && outputs.len() == contacts.len(), "several contacts a sphere ({}), an output each", contacts.len());
        assert!(contacts.iter().any(|c| c.2.tangential != ZERO) && outputs.iter().any(|o| o.3 != ZERO), "histories and rolling torques are covered");
        // The sphere's share of the Hertz energy 8/15 E* √R δ^(5/2) (these materials keep no
        // tangential share), to rounding; none without breakage. The outputs come in the order
        // of the contacts.
        let contacts = breakable_steps[1].0.iter().flatten();
        for ((c, p), b) in contacts.zip(&plain_steps[1].1).zip(&breakable_steps[1].1) {
            let (v, delta) = (&views[b.sphere as usize], c.history.overlap);
            let hertz = breakable.share * 8.0 / 15.0 * breakable.e_star * (v.radius * delta).sqrt() * delta * delta;
            assert!(p.energy == 0.0 && (b.energy - hertz).abs() <= 1e-12 * hertz, "{} J against {hertz} J", b.energy);
        }
    }

    /// One material pair, wheat on wheat, for two materials.
    fn wheat_pairs() -> Vec<Option<MaterialPair>> {
        let wheat = Material::new("wheat", 1300.0, 6.484e7, 0.42).unwrap();
        let it = Interaction::new(0.5, 0.3, 0.05, RollingModel::Cdt, 0.0).unwrap();
        vec![Some(MaterialPair::new(&wheat, &wheat, &it)); 4]
    }

    fn wheat_context<'a>(views: &'a [SphereView], table: &'a [Option<MaterialPair>]) -> Context<'a> {
        Context { views, table, nmat: 2, dt: 1e-6, pieces: LoopPieces::default(), max_overlap: 0.5, all_fit_lanes: true, all_single: false, one_material: false, any_breakable: false, kick: None }
    }

    #[test]
    fn a_pass_after_new_masks_visits_every_sphere() {
        // Sphere 0 holds a contact (from a moving wall, say) but is out of every wall's reach by
        // its mask: until a pass has gone over every sphere, a pass must not skip it.
        let (table, views) = (wheat_pairs(), spheres_at_walls());
        let walls = vec![Wall::new(WallShape::Box(BoxInside { lo: ZERO, hi: [0.02, 0.02, 0.05], open: [false; 6] }), 1)];
        let ctx = wheat_context(&views, &table);
        let mut mask = vec![WallMask::MAX; views.len()];
        mask[0] = 0;
        let mut near = NearWalls::of(mask);
        let stale = WallContact { wall: 0, feature: 7, history: ContactHistory::default() };
        let mut contacts = vec![SphereWallContacts::new(); views.len()];
        let mut scratch = WallScratch::default();
        for swept in [true, false] {
            contacts[0] = SphereWallContacts::from([stale]);
            near.swept = swept;
            let ws = WallStep::new(&walls, 0.0, &near);
            assert!(!part_walls(&ctx, &ws, 0, &mut contacts, &mut scratch));
            assert_eq!(contacts[0].is_empty(), !swept, "swept = {swept}");
            assert!(contacts[1..].iter().all(|c| !c.is_empty()), "the spheres in reach keep their contacts");
        }
    }

    #[test]
    fn walls_past_the_masks_64_are_tested_by_every_sphere() {
        // The box and the turning plate as walls 0 and 1, then as walls 68 and 69 behind 68
        // planes out of every sphere's reach: the same contacts, on the same features.
        let (table, views) = (wheat_pairs(), spheres_at_walls());
        let ctx = wheat_context(&views, &table);
        let mut plate = Wall::new(WallShape::Plane(Plane { point: [0.0, 0.0, 1e-6], normal: [0.0, 0.0, 1.0] }), 1);
        plate.motion.omega = [0.0, 0.0, 3.0];
        let reached = vec![Wall::new(WallShape::Box(BoxInside { lo: ZERO, hi: [0.02, 0.02, 0.05], open: [false; 6] }), 1), plate];
        let far = Wall::new(WallShape::Plane(Plane { point: [0.0, 0.0, 1.0], normal: [0.0, 0.0, 1.0] }), 1);
        let behind: Vec<Wall> = std::iter::repeat_n(far, 68).chain(reached.iter().cloned()).collect();
        let run = |walls: &[Wall]| {
            let near = NearWalls::of(near_walls(&views.iter().map(|v| v.pos).collect::<Vec<_>>(), &views.iter().map(|v| v.radius).collect::<Vec<_>>(), walls, 1e-4).mask);
            let (mut contacts, mut scratch) = (vec![SphereWallContacts::new(); views.len()], WallScratch::default());
            for _ in 0..2 {
                assert!(!part_walls(&ctx, &WallStep::new(walls, 0.0, &near), 0, &mut contacts, &mut scratch));
            }
            let outputs = scratch.outputs.iter().map(|o| (o.sphere, o.force, o.torque_body));
            contacts.iter().flatten().zip(outputs).map(|(c, o)| (c.wall, c.feature, c.history, o)).collect::<Vec<_>>()
        };
        let (first, last) = (run(&reached), run(&behind));
        assert!(first.len() > 2 * views.len() && first.iter().any(|c| c.0 == 0) && first.iter().any(|c| c.0 == 1), "both walls reached");
        assert_eq!(first, last.iter().map(|c| (c.0 - 68, c.1, c.2, c.3)).collect::<Vec<_>>());
    }

    #[test]
    fn a_sphere_clear_of_a_box_finds_none_of_its_faces() {
        // Spheres on a grid through a box open at its top and at one side, inside it, outside
        // it and out through the open faces, of two radii: every sphere the clearance turns
        // away finds no hit in the box's own search; of the centres inside the box, it turns
        // away every one that finds none.
        let open = [false, true, false, false, false, true];
        let b = BoxInside { lo: [0.0, 0.0, 0.0], hi: [0.02, 0.03, 0.04], open };
        let mut moved = Wall::new(WallShape::Box(b.clone()), 0);
        let wall = Wall::new(WallShape::Box(b.clone()), 0);
        let (still, mut scratch, mut hits) = (WallNow::of(&wall, 0.0), MeshScratch::default(), Vec::new());
        let (mut cleared, mut inside_cleared, mut inside_none) = (0, 0, 0);
        for i in -4..=24 {
            for j in -4..=34 {
                for k in -4..=44 {
                    for r in [1e-3, 2.5e-3] {
                        let c = [1e-3 * i as f64, 1e-3 * j as f64 + 3e-4, 1e-3 * k as f64 + 7e-4];
                        hits.clear();
                        wall.hits(c, r, &mut scratch, &mut hits);
                        let inside = (0..3).all(|a| c[a] >= b.lo[a] && c[a] <= b.hi[a]);
                        inside_none += (inside && hits.is_empty()) as usize;
                        if still.clear_of(c, r) {
                            assert!(hits.is_empty(), "sphere at {c:?}, r = {r}, cleared but touches {hits:?}");
                            cleared += 1;
                            inside_cleared += inside as usize;
                        }
                    }
                }
            }
        }
        assert_eq!(inside_cleared, inside_none);
        assert!(inside_none > 1000 && cleared > inside_cleared, "{inside_none} inside touch nothing; {cleared} cleared in all");
        // A displaced box has no clearance: its faces are not where the bounds say.
        moved.motion.displacement = [1e-3, 0.0, 0.0];
        assert!(WallNow::of(&moved, 0.0).clear.is_none());
    }

    #[test]
    fn wall_loads_are_the_same_bits_wherever_the_parts_are_cut() {
        // 300 spheres' loads on three walls (a sphere may press on two), with values whose sums
        // round differently in another grouping.
        let (n, walls_of) = (300, |s: usize| -> Vec<u32> { [vec![0], vec![1, 2], vec![], vec![2], vec![0, 1]][s % 5].clone() });
        let load = |s: usize, wall: u32| {
            let x = ((s * 3 + wall as usize) as f64 * 0.7).sin() * 10f64.powi((s % 7) as i32 - 3);
            (wall, [x, 1.0 / (1.0 + s as f64), -x * 3.1], [1e-3 * x, x * x, 0.1 + x])
        };
        let plane = || Wall::new(WallShape::Plane(Plane { point: ZERO, normal: [0.0, 0.0, 1.0] }), 0);
        let run = |cuts: &[usize]| {
            let scratch: Vec<WallScratch> = cuts
                .windows(2)
                .map(|part| {
                    let mut scratch = WallScratch::default();
                    scratch.loads.start(part[0]..part[1], n);
                    for s in part[0]..part[1] {
                        for (wall, force, torque) in walls_of(s).into_iter().map(|w| load(s, w)) {
                            scratch.loads.add(s, wall, force, torque);
                        }
                    }
                    scratch
                })
                .collect();
            let mut walls = vec![plane(), plane(), plane(), plane()];
            walls[3].force = [1.0; 3]; // a wall without loads this step has none
            wall_loads(&mut walls, &scratch);
            (walls.iter().map(|w| (w.force, w.torque)).collect::<Vec<_>>(), scratch.iter().map(|s| s.loads.records.len()).sum::<usize>())
        };
        // One part: a sum for each wall of each chunk, not a load for every contact.
        let (one, records) = run(&[0, n]);
        let chunks = n.div_ceil(LOAD_CHUNK);
        assert_eq!(records, chunks * 3);
        // Cut inside a chunk, at a chunk's end, into a part smaller than a chunk, and into parts
        // of a sphere each: the same bits.
        for cuts in [vec![0, 100, n], vec![0, 128, n], vec![0, 70, 90, 250, n], (0..=n).collect()] {
            assert_eq!(run(&cuts).0, one, "cuts {cuts:?}");
        }
        // The definition: each wall's chunk sums in sphere order, added in chunk order.
        for (wi, (force, torque)) in one.iter().enumerate() {
            let (mut total_f, mut total_t) = (ZERO, ZERO);
            for c in 0..chunks {
                let loads: Vec<_> = (c * LOAD_CHUNK..((c + 1) * LOAD_CHUNK).min(n)).flat_map(|s| walls_of(s).into_iter().map(move |w| load(s, w))).filter(|l| l.0 as usize == wi).collect();
                if let Some((first, rest)) = loads.split_first() {
                    let (f, t) = rest.iter().fold((first.1, first.2), |(f, t), l| (add(f, l.1), add(t, l.2)));
                    (total_f, total_t) = (add(total_f, f), add(total_t, t));
                }
            }
            assert!(*force == total_f && *torque == total_t, "wall {wi}: {force:?} {torque:?} against {total_f:?} {total_t:?}");
        }
        // The grouping shows in the bits: one sum over all the spheres in order rounds differently.
        let serial = |wi: u32| (0..n).flat_map(|s| walls_of(s).into_iter().map(move |w| load(s, w))).filter(|l| l.0 == wi).fold(ZERO, |f, l| add(f, l.1));
        assert!((0..3).any(|wi| serial(wi) != one[wi as usize].0), "the chunks' grouping is what is tested");
        assert_eq!(one[3], (ZERO, ZERO));
    }
}

//! Contacts of the spheres with the walls: which walls a sphere can reach, one sphere's wall
//! contacts with their histories, and the loads they put on the walls. Each sphere writes only
//! its own contacts, so the pair loop's parts compute those of their own spheres
//! ([`crate::forces::contact_forces`]).
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thin_vec::ThinVec;

use crate::contact::{contact_force, strain_energy, ContactHistory, ContactKinematics, PairParams};
use crate::forces::Context;
use crate::geometry::{Wall, WallHit};
use crate::math::*;
use crate::pair_contacts::{hertz_mindlin_of, inertia_about_contact, inv_mass_at, inv_mass_tangential};
use crate::sphere_view::SphereView;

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
    /// Constant rolling torque on the body (limited per body with its others, [`crate::forces`]).
    #[serde(skip)]
    pub rolling: Vec3,
    #[serde(skip)]
    pub point: Vec3,
    /// The sphere's share of the contact's strain energy (J).
    #[serde(skip)]
    pub energy: f64,
}

/// One sphere's wall contacts. Most spheres of a bed touch no wall: a thin vector is one
/// pointer (8 of a vector's 24 bytes a sphere), its length and capacity kept with its items.
pub type SphereWallContacts = ThinVec<WallContact>;

/// Which walls a sphere needs to test: bit w for wall w < 64 (walls beyond are always tested).
pub type WallMask = u64;

/// The walls of one step, and which of them each sphere needs to test.
pub(crate) struct WallStep<'a> {
    pub walls: &'a [Wall],
    /// Per sphere (moving walls are always tested).
    pub near: &'a [WallMask],
    /// Most spheres of a bed are out of every static wall's reach: they are skipped at once
    /// unless a wall moves (or there are more walls than the mask holds).
    pub test_all: bool,
    /// Per wall, read once a step rather than at every sphere and contact.
    now: Vec<WallNow>,
}

/// What a step reads of a wall's motion.
struct WallNow {
    moving: bool,
    /// Displaced from its rest placement ([`Wall::is_displaced`]).
    displaced: bool,
    /// Translational velocity at the step's time.
    velocity: Vec3,
}

impl<'a> WallStep<'a> {
    pub(crate) fn new(walls: &'a [Wall], time: f64, near: &'a [WallMask]) -> Self {
        let now: Vec<WallNow> =
            walls.iter().map(|w| WallNow { moving: w.motion.is_moving(), displaced: w.is_displaced(), velocity: w.motion.velocity_at(time) }).collect();
        let test_all = walls.len() > 64 || walls.iter().zip(&now).any(|(w, n)| w.enabled && n.moving);
        WallStep { walls, near, test_all, now }
    }
}

/// Buffers one thread reuses from sphere to sphere.
#[derive(Clone, Default)]
pub(crate) struct WallScratch {
    triangles: Vec<u32>,
    hits: Vec<WallHit>,
    /// The sphere's contacts of the last step, read for their history.
    old: SphereWallContacts,
    /// The loads this thread's spheres put on the walls this step, in sphere order (cleared by
    /// [`WallScratch::start_step`]), for [`wall_loads`].
    loads: Vec<WallLoad>,
}

impl WallScratch {
    pub(crate) fn start_step(&mut self) {
        self.loads.clear();
    }
}

/// What one wall contact puts on its wall: the reaction and its torque about the wall's pivot.
/// Formed where the contact is, so that [`wall_loads`] reads these few numbers, not the
/// spheres' contacts: those stay in the cache of the thread that rewrites them next step.
#[derive(Clone, Copy)]
struct WallLoad {
    wall: u32,
    force: Vec3,
    torque: Vec3,
}

/// The wall contacts of sphere `s` (view `v`), replacing its last step's in `contacts`.
/// Returns true if an overlap is too deep.
pub(crate) fn sphere_walls(ctx: &Context, ws: &WallStep, s: usize, v: &SphereView, contacts: &mut SphereWallContacts, scratch: &mut WallScratch) -> bool {
    let near = ws.near[s];
    if near == 0 && !ws.test_all {
        contacts.clear();
        return false;
    }
    let WallScratch { triangles, hits, old, loads } = scratch;
    std::mem::swap(contacts, old);
    contacts.clear();
    let mut too_deep = false;
    let (c, r) = (v.pos, v.radius);
    for (wi, w) in ws.walls.iter().enumerate() {
        let masked_out = wi < 64 && near & (1u64 << wi) == 0 && !ws.now[wi].moving;
        if !w.enabled || masked_out {
            continue;
        }
        hits.clear();
        w.hits_placed(c, r, ws.now[wi].displaced, triangles, hits);
        for hit in hits.iter() {
            too_deep |= hit.overlap > ctx.max_overlap * r;
            let mut hist = old.iter().find(|o| o.wall == wi as u32 && o.feature == hit.feature).map(|o| o.history).unwrap_or_default();
            let mp = ctx.pair(v.material, w.material);
            // Contact point halfway into the overlap, as for sphere pairs: the lever arm of the
            // tangential force is R − δ/2.
            let cp = sub(hit.point, scale(hit.normal, 0.5 * hit.overlap));
            let rho = sub(cp, v.centre);
            let m_star = 1.0 / inv_mass_at(v.inv_mass, v.inv_inertia, rho, hit.normal);
            let m_star_t = 1.0 / inv_mass_tangential(v.inv_mass, v.inv_inertia, rho);
            let p = PairParams {
                hm: hertz_mindlin_of(mp, r, m_star, m_star_t),
                rolling_friction: mp.rolling_friction,
                rolling_model: mp.rolling_model,
                rolling_damping: mp.rolling_damping,
                rolling_inertia_contact: inertia_about_contact(v),
            };
            let vp = add(v.vel, cross(v.omega, rho));
            let vw = w.motion.point_velocity(ws.now[wi].velocity, cp);
            let k = ContactKinematics { normal: hit.normal, overlap: hit.overlap, rel_vel: sub(vp, vw), rel_omega: sub(v.omega, w.motion.omega) };
            let f = contact_force(&k, &p, &mut hist, ctx.dt);
            hist.overlap = hit.overlap;
            let energy = if mp.breakable {
                let (un, ut) = strain_energy(&p, hit.overlap, &hist);
                mp.share * (un + mp.shear_fraction.0 * ut)
            } else {
                0.0
            };
            let lever = cross(rho, f.force);
            let (torque_body, rolling) = if f.constant_torque { (lever, scale(f.rolling, r)) } else { (add(lever, f.rolling), ZERO) };
            // Most spheres at a wall touch one: room for one more contact at a time (a
            // vector's first growth makes room for four).
            if contacts.len() == contacts.capacity() {
                contacts.reserve_exact(1);
            }
            contacts.push(WallContact { wall: wi as u32, feature: hit.feature, history: hist, force: f.force, torque_body, rolling, point: cp, energy });
            let on_wall = scale(f.force, -1.0);
            loads.push(WallLoad { wall: wi as u32, force: on_wall, torque: cross(sub(cp, w.motion.pivot_world()), on_wall) });
        }
    }
    too_deep
}

/// The walls' loads: the reaction of each wall contact, added in sphere order (the parts'
/// `scratch` in order, each in its spheres' order: the same sums on any number of threads).
pub(crate) fn wall_loads<'a>(walls: &mut [Wall], scratch: impl IntoIterator<Item = &'a WallScratch>) {
    for w in walls.iter_mut() {
        w.force = ZERO;
        w.torque = ZERO;
    }
    for l in scratch.into_iter().flat_map(|s| &s.loads) {
        let w = &mut walls[l.wall as usize];
        w.force = add(w.force, l.force);
        w.torque = add(w.torque, l.torque);
    }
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

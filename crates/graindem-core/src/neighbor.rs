//! Neighbour search: a cell grid builds Verlet lists of sphere pairs within the skin; the lists
//! are rebuilt when any sphere has moved more than half the skin, and contact history is carried
//! across rebuilds (and across reorderings of the particle arrays).
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::capacity::reserve_for;
use crate::contact::{has_history, PairHistory};
#[cfg(doc)]
use crate::contact::ContactHistory;
use crate::math::*;

#[derive(Clone, Default, Serialize, Deserialize)]
pub struct NeighborList {
    /// Row k of sphere i is `start[i]..start[i+1]`; partners j > i, sorted.
    pub start: Vec<u32>,
    pub owner: Vec<u32>,
    pub partner: Vec<u32>,
    pub history: Vec<PairHistory>,
    /// Each entry's EPSD rolling torque ([`ContactHistory::rolling`]) while `keep_rolling`
    /// (a pair law has a rolling spring); empty otherwise.
    pub rolling: Vec<Vec3>,
    /// Set through [`NeighborList::set_keep_rolling`], which sizes `rolling` with it.
    keep_rolling: bool,
    /// For each sphere j, the pair slots whose partner is j, `rslot[rstart[j]..rstart[j + 1]]`
    /// (a breaking body finds the spheres near it through them). Made on demand
    /// ([`NeighborList::reverse_index`]): most runs never need it.
    #[serde(skip)]
    pub rstart: Vec<u32>,
    #[serde(skip)]
    pub rslot: Vec<u32>,
    /// `rstart` and `rslot` are those of this list.
    #[serde(skip)]
    reverse_made: bool,
    /// The entries whose partner lies in a later part of the pair loop, ascending, for the
    /// parts (first spheres) in `crossing_cuts`; made on demand ([`NeighborList::make_crossing`]).
    #[serde(skip)]
    pub(crate) crossing: Vec<u32>,
    #[serde(skip)]
    crossing_cuts: Vec<usize>,
    /// Sphere positions when the list was built.
    pub ref_pos: Vec<Vec3>,
    pub builds: u64,
    /// The histories a rebuild carries over, kept for their capacity: the arrays are rewritten
    /// in place, so the allocator sees no new blocks of the list's size at a rebuild (a fresh
    /// allocation of each array at every build left ~12 MB of freed blocks in a 10 000-sphere
    /// process, measured).
    #[serde(skip)]
    carried: Carried,
}

/// The pairs in contact when a rebuild starts (most entries are not), with their histories.
#[derive(Clone, Default)]
struct Carried {
    pairs: Vec<(u32, u32, PairHistory)>,
    /// Their rolling torques, while the list keeps them.
    rolling: Vec<Vec3>,
}

/// Spheres whose rows one task of the rebuild finds: a few hundred rows in one buffer
/// rather than an allocation per row.
const ROWS_PER_TASK: usize = 256;

impl NeighborList {
    pub fn len(&self) -> usize {
        self.partner.len()
    }
    pub fn is_empty(&self) -> bool {
        self.partner.is_empty()
    }

    /// Keep each entry's rolling torque (zero to start with), or drop them all.
    pub(crate) fn set_keep_rolling(&mut self, keep: bool) {
        if keep != self.keep_rolling {
            self.keep_rolling = keep;
            self.rolling = if keep { vec![ZERO; self.len()] } else { Vec::new() };
        }
    }

    /// Makes the reverse index (`rstart`, `rslot`) of this list, unless it is made already.
    pub(crate) fn reverse_index(&mut self) {
        if self.reverse_made {
            return;
        }
        let (n, len) = (self.start.len().saturating_sub(1), self.len());
        let count = &mut self.rstart;
        count.clear();
        reserve_for(count, n + 1);
        count.resize(n + 1, 0);
        for &j in &self.partner {
            count[j as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count[..n].to_vec();
        let rslot = &mut self.rslot;
        rslot.clear();
        reserve_for(rslot, len);
        rslot.resize(len, 0);
        for (k, &j) in self.partner.iter().enumerate() {
            rslot[fill[j as usize] as usize] = k as u32;
            fill[j as usize] += 1;
        }
        self.reverse_made = true;
    }

    /// Makes `crossing`: the entries whose partner lies in a later part than their owner, the
    /// parts starting at the spheres `cuts` (first 0, last the sphere count). Kept until the
    /// next build: the parts of one list are the same from step to step.
    pub(crate) fn make_crossing(&mut self, cuts: &[usize]) {
        if self.crossing_cuts != cuts {
            self.crossing.clear();
            for w in cuts.windows(2) {
                let entries = self.start[w[0]] as usize..self.start[w[1]] as usize;
                self.crossing.extend(entries.filter(|&e| self.partner[e] as usize >= w[1]).map(|e| e as u32));
            }
            self.crossing_cuts.clear();
            self.crossing_cuts.extend_from_slice(cuts);
        }
    }

    /// Rebuild from scratch. `sphere_map` maps the old sphere indices to the new ones (after a
    /// reorder), so the history of pairs still in range is kept.
    pub fn rebuild(&mut self, pos: &[Vec3], radius: &[f64], body: &[u32], skin: f64, sphere_map: Option<&[u32]>) {
        let n = pos.len();
        let grid = CellGrid::new(pos, radius, skin);
        // Each task: the partners of its spheres (j > i, other bodies, within reach), sorted per
        // row, and the row lengths.
        let tasks: Vec<(Vec<u32>, Vec<u32>)> = (0..n.div_ceil(ROWS_PER_TASK))
            .into_par_iter()
            .map(|t| {
                let (mut partners, mut lengths) = (Vec::new(), Vec::with_capacity(ROWS_PER_TASK));
                for i in t * ROWS_PER_TASK..((t + 1) * ROWS_PER_TASK).min(n) {
                    let row_start = partners.len();
                    let (pi, ri) = (pos[i], radius[i]);
                    grid.for_each_near(pi, |j| {
                        let j = j as usize;
                        if j > i && body[j] != body[i] {
                            let cut = ri + radius[j] + skin;
                            if norm2(sub(pos[j], pi)) < cut * cut {
                                partners.push(j as u32);
                            }
                        }
                    });
                    partners[row_start..].sort_unstable();
                    lengths.push((partners.len() - row_start) as u32);
                }
                (partners, lengths)
            })
            .collect();
        drop(grid); // before the list grows: its arrays would add to the rebuild's peak
        // The pairs with a history (those in contact), from the old list before it is rewritten.
        let keep_rolling = self.keep_rolling;
        let with_history = |k: usize| has_history(&self.history[k], self.rolling.get(k));
        let carried = &mut self.carried;
        carried.pairs.clear();
        carried.rolling.clear();
        let count = (0..self.partner.len()).filter(|&k| with_history(k)).count();
        reserve_for(&mut carried.pairs, count);
        if keep_rolling {
            reserve_for(&mut carried.rolling, count);
        }
        for k in (0..self.partner.len()).filter(|&k| with_history(k)) {
            carried.pairs.push((self.owner[k], self.partner[k], self.history[k]));
            if keep_rolling {
                carried.rolling.push(self.rolling[k]);
            }
        }
        let (start, owner, partner) = (&mut self.start, &mut self.owner, &mut self.partner);
        let len = tasks.iter().map(|(partners, _)| partners.len()).sum();
        start.clear();
        owner.clear();
        partner.clear();
        reserve_for(start, n + 1);
        reserve_for(owner, len);
        reserve_for(partner, len);
        start.push(0u32);
        let mut i = 0u32;
        for (partners, lengths) in &tasks {
            partner.extend_from_slice(partners);
            for &len in lengths {
                owner.extend(std::iter::repeat_n(i, len as usize));
                start.push(start[i as usize] + len);
                i += 1;
            }
        }
        drop(tasks);
        let (history, rolling) = (&mut self.history, &mut self.rolling);
        history.clear();
        reserve_for(history, len);
        history.resize(len, PairHistory::default());
        if self.keep_rolling {
            rolling.clear();
            reserve_for(rolling, len);
            rolling.resize(len, ZERO);
        }
        for (c, &(mut a, mut b, h)) in carried.pairs.iter().enumerate() {
            if let Some(map) = sphere_map {
                a = map[a as usize];
                b = map[b as usize];
                if a == u32::MAX || b == u32::MAX {
                    continue;
                }
            }
            let (a, b) = (a.min(b) as usize, a.max(b));
            if a >= n {
                continue;
            }
            let row = &partner[start[a] as usize..start[a + 1] as usize];
            if let Ok(pos_in_row) = row.binary_search(&b) {
                history[start[a] as usize + pos_in_row] = h;
                if self.keep_rolling {
                    rolling[start[a] as usize + pos_in_row] = carried.rolling[c];
                }
            }
        }
        self.reverse_made = false;
        self.crossing_cuts.clear();
        self.ref_pos.clear();
        reserve_for(&mut self.ref_pos, n);
        self.ref_pos.extend_from_slice(pos);
        self.builds += 1;
    }

    /// The list with the reference positions of the spheres `moved` (ascending) moved to
    /// theirs in `pos`, the others' kept: each pair of a moved sphere is tested anew, the other
    /// pairs stay with their histories. The list is then the one a build at the reference
    /// positions gives (tested), so it holds every pair in contact while each sphere is within
    /// skin/2 of its own reference. A build searches around every sphere; this searches around
    /// the moved ones and passes over the list once, in place (no second list at its peak).
    pub fn update(&mut self, pos: &[Vec3], radius: &[f64], body: &[u32], skin: f64, moved: &[u32]) {
        let n = pos.len();
        let mut is_moved = vec![false; n];
        for &k in moved {
            self.ref_pos[k as usize] = pos[k as usize];
            is_moved[k as usize] = true;
        }
        // The moved spheres' pairs, each once (a pair of two moved spheres from its lower one),
        // in list order, with the history each had in the list.
        let grid = CellGrid::new(&self.ref_pos, radius, skin);
        let mut found: Vec<(u32, u32)> = Vec::new();
        let refs = &self.ref_pos;
        for &m in moved {
            let m = m as usize;
            let (pm, rm) = (refs[m], radius[m]);
            grid.for_each_near(pm, |j| {
                let j = j as usize;
                if j != m && body[j] != body[m] && (!is_moved[j] || j > m) {
                    let cut = rm + radius[j] + skin;
                    if norm2(sub(refs[j], pm)) < cut * cut {
                        found.push((m.min(j) as u32, m.max(j) as u32));
                    }
                }
            });
        }
        drop(grid);
        found.sort_unstable();
        let carried: Vec<(PairHistory, Vec3)> = found
            .iter()
            .map(|&(a, b)| {
                let row = self.start[a as usize] as usize..self.start[a as usize + 1] as usize;
                self.partner[row.clone()].binary_search(&b).map_or((PairHistory::default(), ZERO), |k| {
                    (self.history[row.start + k], self.rolling.get(row.start + k).copied().unwrap_or(ZERO))
                })
            })
            .collect();
        // The kept entries to the front, in order; then the found ones merged in from the back.
        let keep_rolling = self.keep_rolling;
        let (owner, partner, history, rolling) = (&mut self.owner, &mut self.partner, &mut self.history, &mut self.rolling);
        let mut kept = 0;
        for k in 0..owner.len() {
            if !is_moved[owner[k] as usize] && !is_moved[partner[k] as usize] {
                (owner[kept], partner[kept], history[kept]) = (owner[k], partner[k], history[k]);
                if keep_rolling {
                    rolling[kept] = rolling[k];
                }
                kept += 1;
            }
        }
        let len = kept + found.len();
        for v in [&mut *owner, &mut *partner] {
            v.truncate(kept);
            reserve_for(v, len);
            v.resize(len, 0);
        }
        history.truncate(kept);
        reserve_for(history, len);
        history.resize(len, PairHistory::default());
        if keep_rolling {
            rolling.truncate(kept);
            reserve_for(rolling, len);
            rolling.resize(len, ZERO);
        }
        let (mut k, mut f) = (kept, found.len());
        while f > 0 {
            let out = k + f - 1;
            if k > 0 && (owner[k - 1], partner[k - 1]) > found[f - 1] {
                k -= 1;
                (owner[out], partner[out], history[out]) = (owner[k], partner[k], history[k]);
                if keep_rolling {
                    rolling[out] = rolling[k];
                }
            } else {
                f -= 1;
                (owner[out], partner[out], history[out]) = (found[f].0, found[f].1, carried[f].0);
                if keep_rolling {
                    rolling[out] = carried[f].1;
                }
            }
        }
        self.start.clear();
        self.start.resize(n + 1, 0);
        for &i in owner.iter() {
            self.start[i as usize + 1] += 1;
        }
        for i in 0..n {
            self.start[i + 1] += self.start[i];
        }
        self.reverse_made = false;
        self.crossing_cuts.clear();
        self.builds += 1;
    }
}

/// Uniform grid with cells no smaller than the largest interaction range.
pub struct CellGrid {
    lo: Vec3,
    inv_cell: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl CellGrid {
    pub fn new(pos: &[Vec3], radius: &[f64], skin: f64) -> Self {
        let r_max = radius.iter().cloned().fold(0.0, f64::max);
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in pos {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if pos.is_empty() {
            lo = ZERO;
            hi = ZERO;
        }
        let mut cell = (2.0 * r_max + skin).max(1e-12);
        // Keep the grid no larger than a few cells per sphere for sparse systems.
        let limit = (4 * pos.len()).max(64) as f64;
        loop {
            let cells: f64 = (0..3).map(|k| ((hi[k] - lo[k]) / cell).floor() + 1.0).product();
            if cells <= limit {
                break;
            }
            cell *= 1.26;
        }
        let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / cell).floor() as usize + 1);
        let ncell = dims[0] * dims[1] * dims[2];
        let inv_cell = 1.0 / cell;
        let cell_of = |p: &Vec3| -> usize {
            let c = [0, 1, 2].map(|k| (((p[k] - lo[k]) * inv_cell) as usize).min(dims[k] - 1));
            (c[0] * dims[1] + c[1]) * dims[2] + c[2]
        };
        let mut start = vec![0u32; ncell + 1];
        let cells: Vec<usize> = pos.iter().map(cell_of).collect();
        for &c in &cells {
            start[c + 1] += 1;
        }
        for c in 0..ncell {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; pos.len()];
        for (i, &c) in cells.iter().enumerate() {
            items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        CellGrid { lo, inv_cell, dims, start, items }
    }

    pub fn cell_index(&self, p: Vec3) -> usize {
        let c = [0, 1, 2].map(|k| (((p[k] - self.lo[k]) * self.inv_cell).max(0.0) as usize).min(self.dims[k] - 1));
        (c[0] * self.dims[1] + c[1]) * self.dims[2] + c[2]
    }

    /// Calls `f` for every item in the 27 cells around `p`.
    #[inline]
    pub fn for_each_near(&self, p: Vec3, mut f: impl FnMut(u32)) {
        let c = [0, 1, 2].map(|k| (((p[k] - self.lo[k]) * self.inv_cell).max(0.0) as usize).min(self.dims[k] - 1));
        let lo = [0, 1, 2].map(|k| c[k].saturating_sub(1));
        let hi = [0, 1, 2].map(|k| (c[k] + 1).min(self.dims[k] - 1));
        for x in lo[0]..=hi[0] {
            for y in lo[1]..=hi[1] {
                let base = (x * self.dims[1] + y) * self.dims[2];
                let (a, b) = (self.start[base + lo[2]] as usize, self.start[base + hi[2] + 1] as usize);
                for &it in &self.items[a..b] {
                    f(it);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The crossing entries are those whose partner lies in a later part, for the parts asked,
    /// and a rebuild (or other parts) makes them anew.
    #[test]
    fn crossing_entries_follow_the_parts_and_the_list() {
        // A row of touching spheres: entries 0-1, 1-2, ..., 4-5.
        let mut pos: Vec<Vec3> = (0..6).map(|k| [1.9 * k as f64, 0.0, 0.0]).collect();
        let (radius, body): (Vec<f64>, Vec<u32>) = ((0..6).map(|_| 1.0).collect(), (0..6).collect());
        let mut nl = NeighborList::default();
        nl.rebuild(&pos, &radius, &body, 0.2, None);
        assert_eq!(nl.partner, vec![1, 2, 3, 4, 5]);
        nl.make_crossing(&[0, 2, 6]);
        assert_eq!(nl.crossing, vec![1]); // 1-2
        nl.make_crossing(&[0, 2, 4, 6]);
        assert_eq!(nl.crossing, vec![1, 3]); // 1-2 and 3-4
        // Sphere 3 leaves the row: the list loses 2-3 and 3-4, and the parts' crossing entry
        // 3-4 goes with it.
        pos[3] = [0.0, 50.0, 0.0];
        nl.rebuild(&pos, &radius, &body, 0.2, None);
        assert_eq!(nl.partner, vec![1, 2, 5]);
        nl.make_crossing(&[0, 2, 4, 6]);
        assert_eq!(nl.crossing, vec![1]);
    }

    /// An update around some moved spheres gives the list a build at the new reference
    /// positions gives, with the histories of the pairs it keeps or finds again.
    #[test]
    fn an_update_gives_the_list_of_a_build_at_the_references() {
        // A lattice of spheres, pairs of them one body, with a little disorder.
        let (r, skin) = (1.0, 0.3);
        let mut pos: Vec<Vec3> = (0..216).map(|k| [2.1 * (k % 6) as f64 + 0.05 * (k % 7) as f64, 2.1 * ((k / 6) % 6) as f64, 2.1 * (k / 36) as f64 + 0.03 * (k % 5) as f64]).collect();
        let radius = vec![r; pos.len()];
        let body: Vec<u32> = (0..pos.len() as u32).map(|k| k / 2).collect();
        for keep_rolling in [false, true] {
            let mut nl = NeighborList::default();
            nl.set_keep_rolling(keep_rolling);
            nl.rebuild(&pos, &radius, &body, skin, None);
            // Every entry a history of its own, to follow where it goes.
            let tag = |a: u32, b: u32| PairHistory { tangential: [a as f64, b as f64, 1.0] };
            for k in 0..nl.len() {
                nl.history[k] = tag(nl.owner[k], nl.partner[k]);
                if keep_rolling {
                    nl.rolling[k] = [0.0, 0.0, (nl.owner[k] * 1000 + nl.partner[k]) as f64];
                }
            }
            let before: Vec<(u32, u32)> = nl.owner.iter().zip(&nl.partner).map(|(&a, &b)| (a, b)).collect();
            // Some spheres move by up to a radius (out of some pairs, into others), a few far.
            let moved: Vec<u32> = vec![0, 7, 8, 40, 41, 99, 100, 150, 215];
            let mut moved_pos = pos.clone();
            for (n, &k) in moved.iter().enumerate() {
                let shift = if n % 4 == 3 { 6.0 } else { 0.3 + 0.2 * n as f64 };
                moved_pos[k as usize] = add(pos[k as usize], [shift, -0.5 * shift, 0.25 * shift]);
            }
            nl.update(&moved_pos, &radius, &body, skin, &moved);
            let mut fresh = NeighborList::default();
            fresh.rebuild(&moved_pos, &radius, &body, skin, None);
            assert_eq!((&nl.start, &nl.owner, &nl.partner, &nl.ref_pos), (&fresh.start, &fresh.owner, &fresh.partner, &fresh.ref_pos));
            assert!(nl.len() != before.len() || nl.partner != before.iter().map(|e| e.1).collect::<Vec<_>>(), "the update changed the list");
            for k in 0..nl.len() {
                let (a, b) = (nl.owner[k], nl.partner[k]);
                let had = before.contains(&(a, b));
                assert_eq!(nl.history[k], if had { tag(a, b) } else { PairHistory::default() }, "pair {a}-{b}");
                if keep_rolling {
                    assert_eq!(nl.rolling[k], if had { [0.0, 0.0, (a * 1000 + b) as f64] } else { ZERO });
                }
            }
            pos.swap(0, 1); // the next round starts from another lattice
        }
    }

    /// A rebuild after the spheres were reordered keeps each pair's history and rolling torque
    /// with that pair, and resets what came out of range.
    #[test]
    fn rebuild_carries_histories_across_a_reorder() {
        let (r, skin) = (1.0, 0.2);
        // 0-1 touch, 1-2 are within the skin, 3 is far from all
        let mut pos = vec![[0.0, 0.0, 0.0], [1.9, 0.0, 0.0], [4.0, 0.0, 0.0], [20.0, 0.0, 0.0]];
        let radius = vec![r; 4];
        let body = vec![0, 1, 2, 3];
        let mut nl = NeighborList::default();
        nl.set_keep_rolling(true);
        nl.rebuild(&pos, &radius, &body, skin, None);
        assert_eq!((nl.owner.clone(), nl.partner.clone()), (vec![0, 1], vec![1, 2]));
        assert_eq!(nl.rolling.len(), 2);
        let touching = PairHistory { tangential: [1e-6, 2e-6, 0.0] };
        (nl.history[0], nl.rolling[0]) = (touching, [0.0, 0.0, 3e-7]);
        // Reverse the order of the spheres (old k goes to 3 - k) and move sphere 2 out of reach.
        pos.reverse();
        pos[1] = [10.0, 0.0, 0.0];
        let map = [3, 2, 1, 0];
        nl.rebuild(&pos, &radius, &[3, 2, 1, 0], skin, Some(&map));
        // The old pair 0-1 is now 2-3, the only entry.
        assert_eq!((nl.owner.clone(), nl.partner.clone()), (vec![2], vec![3]));
        assert_eq!((nl.history[0], nl.rolling[0]), (touching, [0.0, 0.0, 3e-7]));
        nl.set_keep_rolling(false);
        assert!(nl.rolling.is_empty());
        nl.rebuild(&pos, &radius, &[3, 2, 1, 0], skin, None);
        assert_eq!(nl.history[0], touching);
        assert!(nl.rolling.is_empty());
    }
}

//! Where a parallel pass over the spheres cuts its parts (runs of whole bodies): at equal
//! shares of the work as the threads last measured it. The pass says what a sphere's work is
//! to start with (the contact pass: its list entries and itself); each part then times itself,
//! and every [`PASSES`] passes (or at a new list) the cuts move towards equal times. The work
//! differs from place to place (touching pairs, wall contacts) and so does the speed of a core
//! that shares its machine with other work; both show in the times. The results do not depend
//! on the cuts (see [`crate::forces::contact_forces`]), only how long a step takes.
use std::time::Duration;

/// How far a cut moves towards the one that would have equalised the measured times: half
/// the way, so that one noisy list's times do not throw the cuts about.
const DAMPING: f64 = 0.5;

/// Passes timed before the cuts are moved. A settled bed keeps its list for hundreds of steps
/// while the speed of a shared core changes within a second; new cuts cost one serial pass
/// over the list (its crossing entries), a few hundredths of a step on 10 000 spheres.
pub(crate) const PASSES: u32 = 16;

/// The parts' busy times since their cuts were set, and which cuts they were measured with.
#[derive(Clone, Default)]
pub(crate) struct PartBalance {
    /// The cuts (first spheres, then the sphere count) the times were measured with.
    cuts: Vec<usize>,
    busy: Vec<Duration>,
    /// The neighbour-list build and the thread count the cuts were made for.
    made_for: Option<(u64, usize)>,
    passes: u32,
}

impl PartBalance {
    /// Whether the cuts made for list build `build` on `threads` threads are still the ones
    /// to use: they are, until [`PASSES`] passes have been timed with more than one part.
    fn is_current(&self, build: u64, threads: usize) -> bool {
        self.made_for == Some((build, threads)) && (self.passes < PASSES || self.busy.len() < 2)
    }

    /// The cuts for a pass of `parts` parts over `n` spheres (`body`: each sphere's body,
    /// `first`: each body's first sphere) with list build `build` on `threads` threads: the
    /// last ones while current, else new ones at [`PartBalance::targets`], or at equal shares
    /// of the work (`units(s)`: the work before sphere s, rising to `units(n)`), whose parts
    /// are then timed. First spheres of the parts, then `n`; a part left empty is dropped.
    /// Bodies added, removed or broken since the last cuts were made ask for a list build,
    /// but the refresh before it already moves them: the last cuts are kept only while they
    /// still cut these `n` spheres between bodies.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn cuts(&mut self, build: u64, threads: usize, parts: usize, n: usize, units: impl Fn(usize) -> usize, body: &[u32], first: &[u32]) -> &[usize] {
        let inner = || &self.cuts[1..self.cuts.len() - 1];
        let fit = self.cuts.last() == Some(&n) && inner().iter().all(|&s| first[body[s] as usize] as usize == s);
        if !(fit && self.is_current(build, threads)) {
            let total = units(n);
            let targets = self.targets(parts, n, &units).unwrap_or_else(|| (1..parts).map(|p| total * p / parts).collect());
            let mut cuts = vec![0];
            for target in targets {
                // The first sphere with that much work before it, moved back to its body's first.
                let s = partition_point(n, |s| units(s) < target);
                if s < n {
                    let s = first[body[s] as usize] as usize;
                    if s > *cuts.last().unwrap() {
                        cuts.push(s);
                    }
                }
            }
            cuts.push(n);
            self.restart(&cuts, build, threads);
        }
        &self.cuts
    }

    /// The cuts last made (none before a pass).
    #[cfg(test)]
    pub(crate) fn current(&self) -> &[usize] {
        &self.cuts
    }

    /// Starts timing the parts of new `cuts`.
    pub(crate) fn restart(&mut self, cuts: &[usize], build: u64, threads: usize) {
        self.cuts.clear();
        self.cuts.extend_from_slice(cuts);
        self.busy.clear();
        self.busy.resize(cuts.len().saturating_sub(1), Duration::ZERO);
        self.made_for = Some((build, threads));
        self.passes = 0;
    }

    /// Adds one pass's busy time of each part (in part order).
    pub(crate) fn add(&mut self, busy: impl IntoIterator<Item = Duration>) {
        for (total, t) in self.busy.iter_mut().zip(busy) {
            *total += t;
        }
        self.passes += 1;
    }

    /// The work (in units; `units(s)` is the work before sphere s, rising) at which to cut
    /// `parts` parts of `n` spheres: equal shares of the measured times, moved [`DAMPING`] of
    /// the way from the last cuts. None without times for as many parts of as many spheres.
    fn targets(&self, parts: usize, n: usize, units: &impl Fn(usize) -> usize) -> Option<Vec<usize>> {
        let busy: Vec<f64> = self.busy.iter().map(Duration::as_secs_f64).collect();
        let total: f64 = busy.iter().sum();
        if parts < 2 || busy.len() != parts || self.cuts.last() != Some(&n) || total <= 0.0 {
            return None;
        }
        let at: Vec<f64> = self.cuts.iter().map(|&s| units(s) as f64).collect();
        // The measured time as a function of the work: linear within each part.
        let (mut p, mut before) = (0, 0.0);
        let targets = (1..parts).map(|k| {
            let share = total * k as f64 / parts as f64;
            while p + 1 < parts && before + busy[p] < share {
                before += busy[p];
                p += 1;
            }
            let within = if busy[p] > 0.0 { ((share - before) / busy[p]).clamp(0.0, 1.0) } else { 0.5 };
            let equal = at[p] + within * (at[p + 1] - at[p]);
            (at[k] + DAMPING * (equal - at[k])).round() as usize
        });
        Some(targets.collect())
    }
}

/// The first s in 0..n for which `below(s)` is false (`below` true, then false).
fn partition_point(n: usize, below: impl Fn(usize) -> bool) -> usize {
    let (mut lo, mut hi) = (0, n);
    while lo < hi {
        let mid = (lo + hi) / 2;
        if below(mid) {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measured(cuts: &[usize], busy_ms: &[u64]) -> PartBalance {
        let mut b = PartBalance::default();
        b.restart(cuts, 1, busy_ms.len());
        b.add(busy_ms.iter().map(|&t| Duration::from_millis(t)));
        b
    }

    #[test]
    fn cuts_move_half_way_towards_equal_times() {
        // 100 spheres of 2 units each (a sphere and one list entry).
        let units = |s: usize| 2 * s;
        // The second half took three times as long: equal times would cut a third of the way
        // into it (unit 133); half the way there from unit 100 is unit 117.
        assert_eq!(measured(&[0, 50, 100], &[10, 30]).targets(2, 100, &units), Some(vec![117]));
        // Equal times keep the cuts.
        assert_eq!(measured(&[0, 30, 100], &[20, 20]).targets(2, 100, &units), Some(vec![60]));
        // Three parts, the middle one slow: the cuts close in on it.
        let t = measured(&[0, 33, 66, 100], &[10, 40, 10]).targets(3, 100, &units).unwrap();
        assert!(t[0] > 66 && t[1] < 132, "{t:?}");
    }

    #[test]
    fn parts_are_whole_bodies() {
        // A 10-sphere clump, then 10 single spheres: two parts of 10 spheres each.
        let body: Vec<u32> = (0..20).map(|s| s.max(9) - 9).collect();
        let first: Vec<u32> = std::iter::once(0).chain(10..20).collect();
        let mut b = PartBalance::default();
        assert_eq!(b.cuts(0, 2, 2, 20, |s| s, &body, &first), &[0, 10, 20]);
        // Three parts: the first cut falls inside the clump and moves to its start, leaving the
        // first part empty: it is dropped.
        let mut b = PartBalance::default();
        assert_eq!(b.cuts(0, 3, 3, 20, |s| s, &body, &first), &[0, 13, 20]);
        // Measured times move the cut; the same build and threads keep it until timed again.
        let mut b = PartBalance::default();
        b.cuts(0, 2, 2, 20, |s| s, &body, &first);
        b.add([Duration::from_millis(1), Duration::from_millis(3)]);
        assert_eq!(b.cuts(0, 2, 2, 20, |s| s, &body, &first), &[0, 10, 20], "not timed long enough");
        for _ in 1..PASSES {
            b.add([Duration::from_millis(1), Duration::from_millis(3)]);
        }
        // The second part took three times as long: half way from 10 to 13.3, at 12.
        assert_eq!(b.cuts(0, 2, 2, 20, |s| s, &body, &first), &[0, 12, 20]);
    }

    #[test]
    fn cuts_follow_bodies_changed_before_the_list_is_built() {
        // Ten single spheres in two parts.
        let (body, first): (Vec<u32>, Vec<u32>) = ((0..10).collect(), (0..10).collect());
        let mut b = PartBalance::default();
        assert_eq!(b.cuts(0, 2, 2, 10, |s| s, &body, &first), &[0, 5, 10]);
        // Two spheres more (a body broke), the same list build: the cuts cover all twelve.
        let (body, first): (Vec<u32>, Vec<u32>) = ((0..12).collect(), (0..12).collect());
        assert_eq!(b.cuts(0, 2, 2, 12, |s| s, &body, &first), &[0, 6, 12]);
        // Spheres 5 and 6 now one body, the cut at 6 inside it: moved to the body's start.
        let body: Vec<u32> = (0..12).map(|s| if s > 5 { s - 1 } else { s }).collect();
        let first: Vec<u32> = (0..12).filter(|&s| s != 6).collect();
        assert_eq!(b.cuts(0, 2, 2, 12, |s| s, &body, &first), &[0, 5, 12]);
    }

    #[test]
    fn no_targets_without_times_for_these_parts() {
        let units = |s: usize| s;
        assert_eq!(PartBalance::default().targets(2, 100, &units), None, "nothing measured");
        assert_eq!(measured(&[0, 50, 100], &[10, 30]).targets(3, 100, &units), None, "another part count");
        assert_eq!(measured(&[0, 50, 100], &[10, 30]).targets(2, 90, &units), None, "another sphere count");
        assert_eq!(measured(&[0, 50, 100], &[0, 0]).targets(2, 100, &units), None, "no time at all");
        let mut b = measured(&[0, 50, 100], &[10, 30]);
        assert!(b.is_current(1, 2) && !b.is_current(2, 2) && !b.is_current(1, 3));
        for _ in 1..PASSES {
            b.add([Duration::from_millis(1); 2]);
        }
        assert!(!b.is_current(1, 2), "timed long enough to move the cuts");
        let mut one = measured(&[0, 100], &[10]);
        for _ in 0..PASSES {
            one.add([Duration::from_millis(1)]);
        }
        assert!(one.is_current(1, 1), "one part has no cuts to move");
    }
}

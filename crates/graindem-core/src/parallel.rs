//! How the step's loops are shared among threads: the smallest pieces a loop is handed out in
//! ([`LoopPieces`]), the team of threads that runs them ([`Team`]), and the cutting of a loop's
//! arrays into its parts. Below two pieces' worth a loop runs on one thread and pays nothing
//! for the team.
use std::cell::RefCell;
use std::panic::{self, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use smallvec::SmallVec;

/// Smallest pieces of the step's parallel loops. Results do not depend on them (each item
/// writes only its own slot); tests set them small so that small systems are split too.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoopPieces {
    /// Over sphere-pair list entries (the default is ~1 800 settled spheres' worth).
    pub pairs: usize,
    /// Over spheres (a loop over bodies counts their spheres).
    pub items: usize,
}

impl Default for LoopPieces {
    /// A second thread joins a loop of two pieces' worth: on two cores, a 2 500-sphere bed or
    /// 500 five-sphere grains then run 1.5-1.7x faster, while 750 grains' spheres gain nothing
    /// from a split and are left on one thread (measured with the team's hand-offs).
    fn default() -> Self {
        LoopPieces { pairs: 8192, items: 1024 }
    }
}

/// A loop's values one per part (or its cuts), inline up to four: handing out a step's loops
/// then allocates nothing. In vectors, the two-thread step of a bed of 500 grains allocated
/// some 45 of them, and their malloc and free took the caller ~7 000 instructions a step
/// between the loops.
pub(crate) type PerPart<T> = SmallVec<[T; 4]>;

/// `v` cut at the offsets `cuts` (first 0, last `v.len()`) into consecutive pieces, one for
/// each thread's part of a loop.
pub(crate) fn split_mut<'a, T>(mut v: &'a mut [T], cuts: &[usize]) -> PerPart<&'a mut [T]> {
    let mut pieces = PerPart::with_capacity(cuts.len() - 1);
    for w in cuts.windows(2) {
        let (head, tail) = std::mem::take(&mut v).split_at_mut(w[1] - w[0]);
        pieces.push(head);
        v = tail;
    }
    pieces
}

/// The threads that share a run's step loops. Between loops they wait by spinning a short
/// while before they sleep: a step's loops follow one another within tens of microseconds,
/// and a pool that puts its threads to sleep in such gaps pays for a wake-up at every loop of
/// every step (on a 10 000-sphere bed with two threads: 3 340 context switches in 600 steps
/// with rayon's pool, 291 with this team, and 7 % of the step time, measured). Part p of a
/// loop runs on member `p % size` (the calling thread is member 0), so a thread meets the
/// same bodies in a loop from step to step; a part whose member has not started on it when
/// the caller is done with its own runs on the caller.
pub(crate) struct Team {
    size: usize,
    shared: Arc<Shared>,
    /// Started at the first loop with more than one part (small systems never need them).
    workers: RefCell<Option<Vec<JoinHandle<()>>>>,
}

/// How long a member spins for the next loop before it sleeps.
const SPIN: Duration = Duration::from_micros(200);

/// A loop as the members see it: `call(p)` runs part p (of `parts`) unless it is taken.
#[derive(Clone, Copy)]
struct Job {
    call: *const (dyn Fn(usize) + Sync),
    parts: usize,
}

// SAFETY: the closure behind the pointer is Sync, and `Team::map` does not return (nor unwind:
// its `Withdraw` guard) before every member that took the job has left it (`Shared::inside`).
unsafe impl Send for Job {}

struct Shared {
    /// Counts the loops given out; members wait for it to change.
    epoch: AtomicU64,
    /// The loop under way, if any: members take it from here.
    job: Mutex<Option<Job>>,
    /// Members that took the job and have not left it.
    inside: AtomicUsize,
    sleepers: AtomicUsize,
    sleep: Mutex<()>,
    wake: Condvar,
    quit: AtomicBool,
}

impl Team {
    /// A team of the current rayon pool's size (the run's thread setting).
    pub(crate) fn of_pool() -> Team {
        Team::new(rayon::current_num_threads())
    }

    pub(crate) fn new(size: usize) -> Team {
        let shared = Shared {
            epoch: AtomicU64::new(0),
            job: Mutex::new(None),
            inside: AtomicUsize::new(0),
            sleepers: AtomicUsize::new(0),
            sleep: Mutex::new(()),
            wake: Condvar::new(),
            quit: AtomicBool::new(false),
        };
        Team { size: size.max(1), shared: Arc::new(shared), workers: RefCell::new(None) }
    }

    pub(crate) fn size(&self) -> usize {
        self.size
    }

    /// `f(p, piece)` for each piece p, the pieces shared among the members; the results in
    /// piece order. A panic in any part is raised here once every part has stopped.
    pub(crate) fn map<T: Send, R: Send>(&self, pieces: impl Into<PerPart<T>>, f: impl Fn(usize, T) -> R + Sync) -> PerPart<R> {
        let pieces = pieces.into();
        let parts = pieces.len();
        if parts <= 1 || self.size == 1 {
            return pieces.into_iter().enumerate().map(|(p, t)| f(p, t)).collect();
        }
        self.start_workers();
        let slots: PerPart<Mutex<(Option<T>, Option<R>)>> = pieces.into_iter().map(|t| Mutex::new((Some(t), None))).collect();
        let taken: PerPart<AtomicBool> = (0..parts).map(|_| AtomicBool::new(false)).collect();
        let panicked = Mutex::new(None);
        let call = |p: usize| {
            if taken[p].swap(true, Ordering::AcqRel) {
                return;
            }
            let piece = lock(&slots[p]).0.take().expect("a part runs once");
            match panic::catch_unwind(AssertUnwindSafe(|| f(p, piece))) {
                Ok(r) => lock(&slots[p]).1 = Some(r),
                Err(e) => {
                    // The first panic is raised; a later one's payload is dropped here, and
                    // its drop may panic too.
                    let mut first = lock(&panicked);
                    if first.is_none() {
                        *first = Some(e);
                    } else {
                        drop(first);
                        let _ = panic::catch_unwind(AssertUnwindSafe(move || drop(e)));
                    }
                }
            }
        };
        let call_ref: &(dyn Fn(usize) + Sync) = &call;
        // SAFETY: only the lifetime is erased; the job is withdrawn and every member out of it
        // before this function returns.
        let call_ptr = unsafe { std::mem::transmute::<&(dyn Fn(usize) + Sync), &'static (dyn Fn(usize) + Sync)>(call_ref) };
        self.shared.publish(Job { call: call_ptr, parts });
        // Withdrawn however this function is left: declared after the closure and what it
        // reads, the guard is dropped before them.
        let withdraw = Withdraw(&self.shared);
        for p in (0..parts).step_by(self.size) {
            call(p);
        }
        for p in 0..parts {
            call(p); // parts whose members have not started on them
        }
        drop(withdraw);
        if let Some(e) = lock(&panicked).take() {
            panic::resume_unwind(e);
        }
        slots.into_iter().map(|s| s.into_inner().unwrap_or_else(|e| e.into_inner()).1.expect("every part ran")).collect()
    }

    fn start_workers(&self) {
        self.workers.borrow_mut().get_or_insert_with(|| {
            // A member that cannot be started leaves its parts to the caller.
            let start = |member: usize| {
                let (shared, size) = (Arc::clone(&self.shared), self.size);
                std::thread::Builder::new().name(format!("graindem-{member}")).spawn(move || shared.work(member, size)).ok()
            };
            (1..self.size).filter_map(start).collect()
        });
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        self.shared.epoch.fetch_add(1, Ordering::SeqCst);
        drop(lock(&self.shared.sleep));
        self.shared.wake.notify_all();
        for w in self.workers.get_mut().take().into_iter().flatten() {
            let _ = w.join(); // a part's panic was raised by map already
        }
    }
}

impl Shared {
    fn publish(&self, job: Job) {
        *lock(&self.job) = Some(job);
        self.epoch.fetch_add(1, Ordering::SeqCst);
        if self.sleepers.load(Ordering::SeqCst) > 0 {
            drop(lock(&self.sleep));
            self.wake.notify_all();
        }
    }

    /// No member takes the job from now on; returns once those that took it have left it.
    fn withdraw(&self) {
        *lock(&self.job) = None;
        let mut spins = 0u32;
        while self.inside.load(Ordering::Acquire) > 0 {
            // The member still inside may be waiting for this core (three threads on two
            // cores: 0.92 -> 0.86 s with the yields, measured).
            spins += 1;
            pause(spins);
        }
    }

    /// Member `member`'s loop: its parts of each job until the team is dropped.
    fn work(&self, member: usize, size: usize) {
        let mut seen = 0;
        loop {
            seen = self.wait_past(seen);
            if self.quit.load(Ordering::SeqCst) {
                return;
            }
            let job = {
                let slot = lock(&self.job);
                let Some(job) = *slot else { continue };
                self.inside.fetch_add(1, Ordering::AcqRel);
                job
            };
            let _leave = Leave(&self.inside); // also if a part's call unwinds
            for p in (member..job.parts).step_by(size) {
                // SAFETY: the job stays valid while this member is inside it (see `Job`).
                unsafe { (*job.call)(p) };
            }
        }
    }

    /// Waits for an epoch other than `seen` (spinning, then asleep) and returns it.
    fn wait_past(&self, seen: u64) -> u64 {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            let e = self.epoch.load(Ordering::Acquire);
            if e != seen {
                return e;
            }
            spins += 1;
            pause(spins);
            if spins.is_multiple_of(256) && start.elapsed() > SPIN {
                break;
            }
        }
        let mut guard = lock(&self.sleep);
        self.sleepers.fetch_add(1, Ordering::SeqCst);
        let e = loop {
            let e = self.epoch.load(Ordering::SeqCst);
            if e != seen {
                break e;
            }
            guard = self.wake.wait(guard).unwrap_or_else(|e| e.into_inner());
        };
        self.sleepers.fetch_sub(1, Ordering::SeqCst);
        e
    }
}

/// One turn of a spinning wait, the `spins`-th. Every few dozen the core is offered to any
/// other runnable thread: with more threads than cores (two runs at once, or more threads than
/// cores in one), pure spinning took the time the busy threads needed. With nothing else to
/// run, a yield returns at once.
#[inline]
fn pause(spins: u32) {
    if spins.is_multiple_of(64) {
        std::thread::yield_now();
    } else {
        std::hint::spin_loop();
    }
}

/// Withdraws the job of [`Team::map`] when dropped.
struct Withdraw<'a>(&'a Shared);

impl Drop for Withdraw<'_> {
    fn drop(&mut self) {
        self.0.withdraw();
    }
}

/// A member leaving the job when dropped.
struct Leave<'a>(&'a AtomicUsize);

impl Drop for Leave<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

/// A lock whose holder cannot have panicked mid-update (parts' panics are caught outside it).
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A loop's per-part pieces for [`Team::map`]: a vector of pieces, the items of a vector, or
/// a tuple of such zipped part by part.
pub(crate) trait IntoParts {
    type Part;
    fn into_parts(self) -> PerPart<Self::Part>;
}

impl<T> IntoParts for PerPart<T> {
    type Part = T;
    fn into_parts(self) -> PerPart<T> {
        self
    }
}

impl<'a, T> IntoParts for &'a mut Vec<T> {
    type Part = &'a mut T;
    fn into_parts(self) -> PerPart<&'a mut T> {
        self.iter_mut().collect()
    }
}

macro_rules! tuple_into_parts {
    ($($t:ident $v:ident),+) => {
        impl<$($t: IntoParts),+> IntoParts for ($($t,)+) {
            type Part = ($($t::Part,)+);
            fn into_parts(self) -> PerPart<Self::Part> {
                let ($($v,)+) = self;
                $(let mut $v = $v.into_parts().into_iter();)+
                let mut parts = PerPart::new();
                while let ($(Some($v),)+) = ($($v.next(),)+) {
                    parts.push(($($v,)+));
                }
                parts
            }
        }
    };
}
tuple_into_parts!(A a, B b);
tuple_into_parts!(A a, B b, C c);
tuple_into_parts!(A a, B b, C c, D d);
tuple_into_parts!(A a, B b, C c, D d, E e);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_piece_runs_once_and_results_keep_piece_order() {
        for size in [1, 2, 3] {
            let team = Team::new(size);
            for parts in [1, 2, 3, 5, 8] {
                for _ in 0..50 {
                    let runs: Vec<AtomicUsize> = (0..parts).map(|_| AtomicUsize::new(0)).collect();
                    let pieces: Vec<usize> = (0..parts).map(|p| 10 * p).collect();
                    let out = team.map(pieces, |p, piece| {
                        runs[p].fetch_add(1, Ordering::SeqCst);
                        (p, piece + 1)
                    });
                    assert_eq!(out[..], (0..parts).map(|p| (p, 10 * p + 1)).collect::<Vec<_>>(), "size {size}, {parts} parts");
                    assert!(runs.iter().all(|r| r.load(Ordering::SeqCst) == 1), "size {size}, {parts} parts");
                }
            }
        }
    }

    #[test]
    fn parts_run_on_the_other_members_while_they_wait() {
        // Part 1 waits for part 0 to start: with one thread doing both in order it would wait
        // forever, so this finishes only if member 1 takes part 1 (the caller's part 0 is
        // first: it would run part 1 itself only after part 0 returns).
        let team = Team::new(2);
        for _ in 0..20 {
            let started = AtomicBool::new(false);
            let out = team.map(vec![0, 1], |p, _| {
                if p == 0 {
                    let t = Instant::now();
                    while !started.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(5) {
                        std::hint::spin_loop();
                    }
                    started.load(Ordering::SeqCst)
                } else {
                    started.store(true, Ordering::SeqCst);
                    true
                }
            });
            assert_eq!(out[..], [true, true], "part 0 never saw part 1 start");
        }
    }

    #[test]
    fn a_part_that_panics_panics_the_loop_and_the_team_carries_on() {
        let team = Team::new(2);
        for bad in [0, 1] {
            let r = panic::catch_unwind(AssertUnwindSafe(|| team.map(vec![0, 1], |p, _| if p == bad { panic!("part {p} fails") } else { p })));
            let msg = r.expect_err("the panic is raised").downcast::<String>().unwrap();
            assert_eq!(*msg, format!("part {bad} fails"));
            assert_eq!(team.map(vec![5, 6], |_, x| x * 2)[..], [10, 12]);
        }
    }

    #[test]
    fn payloads_whose_drop_panics_neither_hang_nor_outlive_the_loop() {
        // Every part panics with a payload whose drop panics: one is raised, the others are
        // dropped inside the loop, on the caller or on a member (which before left the loop
        // unwinding past its members, or a member inside it for ever).
        struct Bomb(bool);
        impl Drop for Bomb {
            fn drop(&mut self) {
                if self.0 {
                    panic!("payload dropped");
                }
            }
        }
        let team = Team::new(3);
        for _ in 0..20 {
            let r = panic::catch_unwind(AssertUnwindSafe(|| team.map(vec![0, 1, 2], |_, _: i32| -> i32 { panic::panic_any(Bomb(true)) })));
            let mut payload = r.expect_err("a part's panic is raised");
            payload.downcast_mut::<Bomb>().expect("the payload is a part's").0 = false;
            assert_eq!(team.map(vec![1, 2, 3], |_, x| x)[..], [1, 2, 3]);
        }
    }

    #[test]
    fn pieces_zip_part_by_part() {
        let (mut a, mut b) = (vec![1, 2, 3, 4], vec![5, 6]);
        let mut extra = vec!['x', 'y'];
        let parts = (split_mut(&mut a, &[0, 3, 4]), (split_mut(&mut b, &[0, 1, 2]), &mut extra)).into_parts();
        assert_eq!(parts.len(), 2);
        let ((a1, (b1, e1)), (a2, (b2, e2))) = (&parts[0], &parts[1]);
        assert_eq!((&a1[..], &b1[..], **e1), (&[1, 2, 3][..], &[5][..], 'x'));
        assert_eq!((&a2[..], &b2[..], **e2), (&[4][..], &[6][..], 'y'));
    }
}

//! The first look at a run of list entries: which pairs touch this step and which are apart.
//! A bed's list holds about two entries for every touching pair, so this test runs on every
//! entry of every step. Where the CPU has AVX2 it tests four entries at a time, each sphere's
//! centre and radius loaded in one; the test is the same IEEE operations in the same order, so
//! the same entries come out either way (tested).
use crate::math::*;
use crate::pair_contacts::RUN;
use crate::sphere_view::SphereView;

/// Sorts a run's entries (`owner[e]`, `partner[e]`, at most [`RUN`]) into those whose spheres
/// touch (their indices `e` into `touching`, in order) and those apart (into `parted`), leaving
/// out those whose partner is at or past `limit` (computed elsewhere). Returns the two counts.
// Once per run, kept out of the pair pass: inlined there, the one-by-one loop reloaded its
// arrays from the stack at every entry (38 instructions a sphere-step more, 10 000 spheres).
#[inline(never)]
pub(crate) fn sort_entries(views: &[SphereView], owner: &[u32], partner: &[u32], limit: u32, touching: &mut [u32; RUN], parted: &mut [u32; RUN]) -> (usize, usize) {
    assert!(owner.len() <= RUN && partner.len() == owner.len(), "a run of at most RUN entries");
    #[cfg(target_arch = "x86_64")]
    if crate::lanes::use_avx2() {
        // SAFETY: the CPU has AVX2, checked just above.
        if let Some(counts) = unsafe { sort_entries_avx2(views, owner, partner, limit, touching, parted) } {
            return counts;
        }
    }
    sort_entries_from(views, owner, partner, limit, touching, parted, (0, 0, 0))
}

/// The one-by-one test, from entry `e` with `n` touching and `m` apart found before it.
#[inline(always)]
fn sort_entries_from(views: &[SphereView], owner: &[u32], partner: &[u32], limit: u32, touching: &mut [u32; RUN], parted: &mut [u32; RUN], (e, n, m): (usize, usize, usize)) -> (usize, usize) {
    // Whether a pair touches is a coin toss in a bed: every entry is written and only the
    // touching ones counted, instead of a branch the CPU mispredicts half the time. The
    // pairs apart are listed the same way.
    let (mut n, mut m) = (n, m);
    for (e, (&i, &j)) in owner.iter().zip(partner).enumerate().skip(e) {
        let (a, b) = (&views[i as usize], &views[j as usize]);
        let cut = a.radius + b.radius;
        let apart = norm2(sub(a.pos, b.pos)) >= cut * cut;
        let crossing = j >= limit;
        // n, m <= e < RUN: the masks only tell the compiler so.
        touching[n & (RUN - 1)] = e as u32;
        n += usize::from(!apart & !crossing);
        parted[m & (RUN - 1)] = e as u32;
        m += usize::from(apart & !crossing);
    }
    (n, m)
}

// A view starts with its centre and radius: one 256-bit load gives a sphere's (x, y, z, r).
#[cfg(target_arch = "x86_64")]
const _: () = assert!(std::mem::offset_of!(SphereView, pos) == 0 && std::mem::offset_of!(SphereView, radius) == 24);

/// How many lanes each 4-bit mask selects (a table: AVX2 alone does not promise `popcnt`).
#[cfg(target_arch = "x86_64")]
const PACKED: [u8; 16] = [0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4];

/// For each 4-bit mask, the byte shuffle that packs the 32-bit lanes it selects to the front.
#[cfg(target_arch = "x86_64")]
const PACK: [[u8; 16]; 16] = {
    let mut table = [[0x80u8; 16]; 16];
    let mut mask = 0;
    while mask < 16 {
        let (mut lane, mut to) = (0, 0);
        while lane < 4 {
            if mask & (1 << lane) != 0 {
                let mut b = 0;
                while b < 4 {
                    table[mask][4 * to + b] = (4 * lane + b) as u8;
                    b += 1;
                }
                to += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// [`sort_entries`] four entries at a time; the run's last entries (under four) one by one.
/// None, and nothing written, if some index is past the views (the one-by-one test then
/// reports it as out of bounds) or not below i32::MAX (the partners are compared as i32; the
/// one-by-one test then sorts the run).
// Gathers (vgatherdpd) made the pass slower than one entry at a time on this machine's Skylake
// cores: each sphere's four doubles are loaded whole and the entries' vectors transposed.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sort_entries_avx2(views: &[SphereView], owner: &[u32], partner: &[u32], limit: u32, touching: &mut [u32; RUN], parted: &mut [u32; RUN]) -> Option<(usize, usize)> {
    use std::arch::x86_64::*;
    // Every index is checked here, once, so that the loads below read only the views.
    let top = owner.iter().chain(partner).copied().max().unwrap_or(0);
    if top as usize >= views.len() || top >= i32::MAX as u32 {
        return None;
    }
    // The partners, below i32::MAX, compare as i32; a limit above that crosses none of them.
    let limits = _mm_set1_epi32(limit.min(i32::MAX as u32) as i32);
    let (mut n, mut m, mut e) = (0, 0, 0);
    let mut entries = _mm_setr_epi32(0, 1, 2, 3);
    while e + 4 <= owner.len() {
        // (dx, dy, dz, ri + rj) of entry e + k
        let entry = |k: usize| {
            // SAFETY: e + k < owner.len() = partner.len(); both indices are below views.len()
            // (checked above), and a view's first four doubles are its centre and radius.
            let (a, b) = unsafe {
                let (i, j) = (*owner.get_unchecked(e + k), *partner.get_unchecked(e + k));
                (_mm256_loadu_pd(views.as_ptr().add(i as usize) as *const f64), _mm256_loadu_pd(views.as_ptr().add(j as usize) as *const f64))
            };
            _mm256_blend_pd::<0b1000>(_mm256_sub_pd(a, b), _mm256_add_pd(a, b))
        };
        let [dx, dy, dz, cut] = transpose([entry(0), entry(1), entry(2), entry(3)]);
        // norm2: (x² + y²) + z², as the one-by-one test sums it
        let d2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
        // >= of two f64: false for a NaN, as in the one-by-one test
        let apart = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(d2, _mm256_mul_pd(cut, cut))) as usize;
        // SAFETY: e + 4 <= partner.len()
        let j = unsafe { _mm_loadu_si128(partner.as_ptr().add(e) as *const __m128i) };
        let inside = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpgt_epi32(limits, j))) as usize;
        let (close, away) = (!apart & inside & 15, apart & inside);
        // SAFETY: each store writes 4 slots from n or m, both <= e <= RUN - 4.
        unsafe {
            _mm_storeu_si128(touching.as_mut_ptr().add(n) as *mut __m128i, pack(entries, close));
            _mm_storeu_si128(parted.as_mut_ptr().add(m) as *mut __m128i, pack(entries, away));
        }
        n += PACKED[close] as usize;
        m += PACKED[away] as usize;
        entries = _mm_add_epi32(entries, _mm_set1_epi32(4));
        e += 4;
    }
    Some(sort_entries_from(views, owner, partner, limit, touching, parted, (e, n, m)))
}

/// Four vectors' lanes regrouped: lane l of output c is lane c of input l.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn transpose(v: [std::arch::x86_64::__m256d; 4]) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    let (lo01, hi01) = (_mm256_unpacklo_pd(v[0], v[1]), _mm256_unpackhi_pd(v[0], v[1]));
    let (lo23, hi23) = (_mm256_unpacklo_pd(v[2], v[3]), _mm256_unpackhi_pd(v[2], v[3]));
    [
        _mm256_permute2f128_pd::<0x20>(lo01, lo23),
        _mm256_permute2f128_pd::<0x20>(hi01, hi23),
        _mm256_permute2f128_pd::<0x31>(lo01, lo23),
        _mm256_permute2f128_pd::<0x31>(hi01, hi23),
    ]
}

/// The lanes of `entries` selected by `mask`, packed to the front.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn pack(entries: std::arch::x86_64::__m128i, mask: usize) -> std::arch::x86_64::__m128i {
    use std::arch::x86_64::*;
    // SAFETY: PACK[mask] is 16 bytes.
    _mm_shuffle_epi8(entries, unsafe { _mm_loadu_si128(PACK[mask].as_ptr() as *const __m128i) })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Spheres on a jittered line, some pairs just touching, some exactly at contact distance.
    fn views(count: usize) -> Vec<SphereView> {
        (0..count)
            .map(|k| {
                let r = 1e-3 * (1.0 + (k % 3) as f64 * 0.25);
                let x = 1.9e-3 * k as f64 + if k % 5 == 0 { 1e-4 } else { 0.0 };
                SphereView { pos: [x, 1e-4 * (k % 2) as f64, 0.0], radius: r, ..Default::default() }
            })
            .collect()
    }

    #[test]
    fn entries_four_at_a_time_sort_as_one_by_one() {
        let mut v = views(300);
        // A pair exactly at contact (apart: the test is >=) and one with a NaN position (touching).
        v[7].pos = [v[6].pos[0] + v[6].radius + v[7].radius, v[6].pos[1], 0.0];
        v[9].pos[2] = f64::NAN;
        let (mut owner, mut partner) = (Vec::new(), Vec::new());
        for i in 0..v.len() as u32 {
            for d in 1..4 {
                if i + d < v.len() as u32 {
                    owner.push(i);
                    partner.push(i + d);
                }
            }
        }
        let run = |owner: &[u32], partner: &[u32], portable: bool, len: usize, limit: u32| {
            crate::lanes::PORTABLE.store(portable, std::sync::atomic::Ordering::SeqCst);
            let (mut t, mut p) = (Box::new([0; RUN]), Box::new([0; RUN]));
            let counts = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| sort_entries(&v, &owner[..len], &partner[..len], limit, &mut t, &mut p)));
            crate::lanes::PORTABLE.store(false, std::sync::atomic::Ordering::SeqCst);
            counts.map(|(n, m)| (t[..n].to_vec(), p[..m].to_vec()))
        };
        for (len, limit) in [(RUN, u32::MAX), (RUN, 150), (RUN - 3, 40), (6, u32::MAX), (3, u32::MAX), (0, 5)] {
            let (touching, parted) = run(&owner, &partner, false, len, limit).unwrap();
            assert_eq!((touching.clone(), parted.clone()), run(&owner, &partner, true, len, limit).unwrap(), "{len} entries, limit {limit}");
            if len == RUN && limit == u32::MAX {
                assert!(!touching.is_empty() && !parted.is_empty(), "both kinds are tested");
                let e = owner.iter().zip(&partner).position(|(&i, &j)| (i, j) == (6, 7)).unwrap() as u32;
                assert!(parted.contains(&e), "spheres exactly at contact distance are apart");
            }
        }
        // An index past the views is refused as one by one (a bounds panic), not read.
        partner[10] = v.len() as u32;
        assert!(run(&owner, &partner, false, RUN, u32::MAX).is_err());
    }
}

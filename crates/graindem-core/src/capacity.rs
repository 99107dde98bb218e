//! Growth of the engine's long-lived arrays.

/// Makes room in `v` for `len` elements; when it must grow, to `len` and an eighth more
/// rather than to twice its capacity. The neighbour list's arrays grow a little at each
/// rebuild while a bed compacts and are kept for the rest of the run, so doubling left up
/// to half of each unused (~10 MB of a 50 000-sphere bed's heap with the wall contacts' first
/// growth, measured).
pub(crate) fn reserve_for<T>(v: &mut Vec<T>, len: usize) {
    if v.capacity() < len {
        v.reserve_exact(len + len / 8 - v.len());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grows_by_an_eighth_and_only_when_needed() {
        let mut v: Vec<u32> = Vec::with_capacity(10);
        reserve_for(&mut v, 8);
        assert_eq!(v.capacity(), 10);
        v.extend([1, 2, 3]);
        reserve_for(&mut v, 800);
        assert!((900..1000).contains(&v.capacity()), "{}", v.capacity()); // 900, or a little more
        assert_eq!(v, [1, 2, 3]);
    }
}

//! How finely the step's loops are shared among threads. On the 2-core machines this was
//! measured on, handing a piece of a loop to the second thread costs more than the piece saves
//! unless the piece is large: a 2 500-sphere bed ran 0.75–0.84× its one-thread speed with
//! pieces of 1 024 pairs and bodies, and at its one-thread speed with the defaults below (then
//! its loops are not split); the 10 000-sphere bed was within run-to-run noise for both. Below
//! the minimums a loop runs on one thread and pays nothing for the pool.
use serde::{Deserialize, Serialize};

/// Smallest pieces of the step's parallel loops. Results do not depend on them (each item
/// writes only its own slot); tests set them small so that small systems are split too.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoopPieces {
    /// Over sphere-pair list entries (the default is ~3 500 spheres' worth).
    pub pairs: usize,
    /// Over spheres or bodies.
    pub items: usize,
}

impl Default for LoopPieces {
    fn default() -> Self {
        LoopPieces { pairs: 16384, items: 4096 }
    }
}

/// `v` cut at the offsets `cuts` (first 0, last `v.len()`) into consecutive pieces, one for
/// each thread's part of a loop.
pub(crate) fn split_mut<'a, T>(mut v: &'a mut [T], cuts: &[usize]) -> Vec<&'a mut [T]> {
    let mut pieces = Vec::with_capacity(cuts.len() - 1);
    for w in cuts.windows(2) {
        let (head, tail) = std::mem::take(&mut v).split_at_mut(w[1] - w[0]);
        pieces.push(head);
        v = tail;
    }
    pieces
}

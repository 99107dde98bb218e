//! How finely the step's loops are shared among threads. Handing a piece of a loop to another
//! thread costs a wake-up, 10–30 µs on the 2-core machines this was measured on, so a loop is
//! only split into pieces that take well over that: small systems then run their loops on one
//! thread and pay nothing for the pool.

/// Smallest piece of a loop over sphere pairs (~0.1 µs an entry: ~100 µs a piece).
pub(crate) const MIN_PAIRS: usize = 1024;
/// Smallest piece of a loop over spheres or bodies (~0.04 µs an item: ~100 µs a piece).
pub(crate) const MIN_ITEMS: usize = 1024;

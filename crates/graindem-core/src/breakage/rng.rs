//! Counter-based random numbers: every draw is a hash of (seed, body id, stream, counter), so a
//! particle's numbers do not depend on the order bodies are processed or on the thread count.

/// SplitMix64 finaliser (Steele, Lea & Flood 2014).
#[inline]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform number in (0, 1) for the key.
pub fn uniform(seed: u64, id: u64, stream: u64, counter: u64) -> f64 {
    let h = mix(mix(mix(seed ^ 0x9e37_79b9_7f4a_7c15).wrapping_add(id)).wrapping_add(stream.wrapping_mul(0x632b_e59b_d9b4_e019)).wrapping_add(counter));
    ((h >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

/// A standard normal number for the key (Box–Muller on two uniforms).
pub fn normal(seed: u64, id: u64, stream: u64, counter: u64) -> f64 {
    let u1 = uniform(seed, id, stream, 2 * counter);
    let u2 = uniform(seed, id, stream, 2 * counter + 1);
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// Streams, so different uses of one body's key never share numbers.
pub const STREAM_FRACTURE_ENERGY: u64 = 1;
pub const STREAM_PROGENY: u64 = 2;

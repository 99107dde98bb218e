fn main() {
    let a: Vec<String> = std::env::args().collect();
    let mut sim = graindem_core::io::checkpoint::load(std::path::Path::new(&a[1])).expect("ckpt");
    let steps: u64 = a[2].parse().unwrap();
    let threads: usize = a[3].parse().unwrap();
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| sim.run(steps, |_, _| true)).expect("run");
    let b = &sim.particles.bodies;
    let mut h: u64 = 1469598103934665603;
    for v in b.pos.iter().chain(b.omega.iter()).chain(b.vel.iter()) { for x in v { h = (h ^ x.to_bits()).wrapping_mul(1099511628211); } }
    println!("{h:016x}");
}

//! Checks that an engine change keeps results bit for bit: continue a checkpoint and print one
//! hash of every body's position, spin and velocity bits (FNV-1a). Compare builds, or threads.
//! `cargo run --release -p graindem-core --example state_hash -- BED.ckpt STEPS THREADS`
fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: state_hash CHECKPOINT STEPS THREADS");
        std::process::exit(2);
    }
    let mut sim = graindem_core::io::checkpoint::load(std::path::Path::new(&args[1])).expect("checkpoint");
    let steps: u64 = args[2].parse().expect("STEPS");
    let threads: usize = args[3].parse().expect("THREADS");
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| sim.run(steps, |_, _| true)).expect("run");
    let b = &sim.particles.bodies;
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for v in b.pos.iter().chain(&b.omega).chain(&b.vel) {
        for x in v {
            hash = (hash ^ x.to_bits()).wrapping_mul(0x0100_0000_01b3);
        }
    }
    println!("{hash:016x}");
}

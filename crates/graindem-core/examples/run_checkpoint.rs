//! Profiling harness: continue a checkpoint for a number of steps and print the throughput.
//! `cargo run --release -p graindem-core --example run_checkpoint -- BED.ckpt STEPS THREADS [--hash]`
//! (under `perf record` or `valgrind --tool=callgrind` to see where the time goes). `--hash`
//! also prints a hash (FNV-1a) of every body's position, spin and velocity bits at the end, and
//! one of the walls' loads, to check that an engine change, or a thread count, leaves the
//! results bit for bit the same. `PIECES=PAIRS,ITEMS` in the environment sets the loops'
//! smallest pieces (`LoopPieces`), `SKIN=METRES` the neighbour list's skin.
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: run_checkpoint CHECKPOINT STEPS THREADS [--hash]");
        std::process::exit(2);
    }
    let mut sim = graindem_core::io::checkpoint::load(std::path::Path::new(&args[1])).expect("checkpoint");
    let steps: u64 = args[2].parse().expect("STEPS");
    let threads: usize = args[3].parse().expect("THREADS");
    if let Ok(p) = std::env::var("PIECES") {
        let v: Vec<usize> = p.split(',').filter_map(|x| x.parse().ok()).filter(|&x| x >= 1).collect();
        let [pairs, items] = v[..] else { panic!("PIECES = {p:?} must be two integers >= 1: PAIRS,ITEMS") };
        sim.pieces = graindem_core::parallel::LoopPieces { pairs, items };
    }
    if let Ok(skin) = std::env::var("SKIN") {
        sim.set_skin(skin.parse().expect("SKIN in metres")).expect("SKIN");
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    let n = sim.particles.spheres.pos.len();
    let t = Instant::now();
    pool.install(|| sim.run(steps, |_, _| true)).expect("run");
    let secs = t.elapsed().as_secs_f64();
    let (contacts, overlap) = sim.contact_statistics();
    println!(
        "{n} spheres, {steps} steps, {threads} threads: {secs:.3} s, {:.3e} sphere-steps/s, {:.2} contacts/sphere, mean overlap {:.3e} m, {} list builds",
        n as f64 * steps as f64 / secs,
        2.0 * contacts as f64 / n as f64,
        overlap,
        sim.neighbor_builds()
    );
    if args.get(4).map(String::as_str) == Some("--hash") {
        let b = &sim.particles.bodies;
        println!("state hash {:016x}", fnv1a(b.pos.iter().chain(&b.omega).chain(&b.vel)));
        println!("orientation hash {:016x}", fnv1a_values(b.orient.iter().flatten().chain(b.ang_mom.iter().flatten()).copied()));
        println!("wall load hash {:016x}", fnv1a(sim.walls.iter().flat_map(|w| [&w.force, &w.torque])));
    }
}

/// FNV-1a over the bits of the vectors' components.
fn fnv1a<'a>(vectors: impl Iterator<Item = &'a [f64; 3]>) -> u64 {
    fnv1a_values(vectors.flatten().copied())
}

/// FNV-1a over the bits of the values.
fn fnv1a_values(values: impl Iterator<Item = f64>) -> u64 {
    values.fold(0xcbf2_9ce4_8422_2325, |hash, x| (hash ^ x.to_bits()).wrapping_mul(0x0100_0000_01b3))
}

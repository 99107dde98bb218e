//! How long one cache line takes to go from one thread to another and back: the latency every
//! hand-off between the step's threads pays. On a virtual machine it moves with where the host
//! places the two cores (this project's 2-core machine: 75 to 640 ns within minutes), and a
//! two-thread step, which hands its loops over and back three times, moves with it; the peer
//! bench (`benches/peer/liggghts_bed.py`) prints it beside each two-thread window.
//! `cargo run --release -p graindem-core --example core_round_trip` prints the median of
//! batches, in nanoseconds.
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

const BATCHES: usize = 21;
const TRIPS: u64 = 5_000;

fn main() {
    // On one core the two spinning threads would take turns by time slices, for minutes.
    if std::thread::available_parallelism().map_or(1, usize::from) < 2 {
        eprintln!("core_round_trip needs two cores; this machine offers one");
        std::process::exit(1);
    }
    // The caller writes an odd number, the other thread answers with the next even one.
    let line = Arc::new(AtomicU64::new(0));
    let other = Arc::clone(&line);
    let answer = std::thread::spawn(move || {
        for k in 0..BATCHES as u64 * TRIPS {
            while other.load(Ordering::Acquire) != 2 * k + 1 {
                std::hint::spin_loop();
            }
            other.store(2 * k + 2, Ordering::Release);
        }
    });
    let mut batches: Vec<f64> = (0..BATCHES as u64)
        .map(|b| {
            let start = Instant::now();
            for k in b * TRIPS..(b + 1) * TRIPS {
                line.store(2 * k + 1, Ordering::Release);
                while line.load(Ordering::Acquire) != 2 * k + 2 {
                    std::hint::spin_loop();
                }
            }
            start.elapsed().as_nanos() as f64 / TRIPS as f64
        })
        .collect();
    answer.join().expect("the answering thread");
    batches.sort_by(f64::total_cmp);
    println!("{:.0}", batches[BATCHES / 2]);
}

//! graindem-core: the DEM engine of graindem.
//!
//! Multi-sphere rigid grains, Hertz–Mindlin contact with rolling resistance, analytic and
//! triangle-mesh walls with prescribed motion, Verlet neighbour lists, deterministic threading.
pub mod breakage;
mod capacity;
pub mod column;
pub mod contact;
pub mod error;
pub mod forces;
pub mod geometry;
pub mod integrate;
pub mod io;
pub mod lanes;
pub mod material;
pub mod math;
pub mod neighbor;
mod pair_contacts;
mod pair_filter;
pub mod parallel;
mod part_balance;
pub mod shape;
pub mod simulation;
mod sphere_view;
pub mod state;
pub mod wall_contacts;

pub use error::SimError;
pub use material::{Interaction, Material, RollingModel};
pub use simulation::Simulation;

pub const VERSION: &str = env!("CARGO_PKG_VERSION");

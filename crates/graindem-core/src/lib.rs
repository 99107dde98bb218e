//! graindem-core: the DEM engine of graindem.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

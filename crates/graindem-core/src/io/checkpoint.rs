//! Checkpoints: the whole simulation state in CBOR (a portable, self-describing binary format),
//! behind a header naming the format and its version. Floats are stored bit-exactly, so a run
//! continued from a checkpoint is bit-identical to an uninterrupted one.
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

use crate::error::SimError;
use crate::simulation::Simulation;

pub const FORMAT: &str = "graindem-checkpoint";
/// Raised whenever the stored state changes shape; older files are refused with a message.
pub const FORMAT_VERSION: u32 = 3;

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    format: String,
    format_version: u32,
    graindem_version: String,
    simulation: Simulation,
}

/// Write atomically: to a temporary file beside the target, then rename.
pub fn save(sim: &Simulation, path: &Path) -> Result<(), SimError> {
    let ck = Checkpoint {
        format: FORMAT.into(),
        format_version: FORMAT_VERSION,
        graindem_version: crate::VERSION.into(),
        simulation: sim.clone(),
    };
    let mut buf = Vec::new();
    ciborium::into_writer(&ck, &mut buf).map_err(|e| SimError::Io(format!("encoding checkpoint: {e}")))?;
    write_atomic(path, &buf)
}

pub fn load(path: &Path) -> Result<Simulation, SimError> {
    let bytes = std::fs::read(path).map_err(|e| SimError::Io(format!("{}: {e}", path.display())))?;
    // The header is read on its own first, so an old or foreign file gets a clear message.
    #[derive(Deserialize)]
    struct Header {
        format: String,
        format_version: u32,
        graindem_version: String,
    }
    let h: Header = ciborium::from_reader(&bytes[..])
        .map_err(|e| SimError::Io(format!("{}: not a graindem checkpoint ({e})", path.display())))?;
    if h.format != FORMAT || h.format_version != FORMAT_VERSION {
        return Err(SimError::Io(format!(
            "{}: format '{}' version {} (written by graindem {}) is not readable by graindem {} (expects '{FORMAT}' version {FORMAT_VERSION})",
            path.display(),
            h.format,
            h.format_version,
            h.graindem_version,
            crate::VERSION
        )));
    }
    let ck: Checkpoint = ciborium::from_reader(&bytes[..])
        .map_err(|e| SimError::Io(format!("{}: damaged graindem checkpoint ({e})", path.display())))?;
    let mut sim = ck.simulation;
    sim.after_load();
    Ok(sim)
}

pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SimError> {
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    let err = |e: std::io::Error| SimError::Io(format!("{}: {e}", path.display()));
    {
        let mut f = std::fs::File::create(&tmp).map_err(err)?;
        f.write_all(bytes).map_err(err)?;
        f.sync_all().map_err(err)?;
    }
    std::fs::rename(&tmp, path).map_err(err)
}

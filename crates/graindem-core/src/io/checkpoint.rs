//! Checkpoints: the whole simulation state in CBOR (a portable, self-describing binary format),
//! behind a header naming the format and its version. Floats are stored bit-exactly, so a run
//! continued from a checkpoint is bit-identical to an uninterrupted one.
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

use crate::error::SimError;
use crate::simulation::Simulation;

pub const FORMAT: &str = "graindem-checkpoint";
/// Raised whenever the stored state changes shape; files of other versions are refused with a
/// message, except those in [`READABLE_VERSIONS`].
pub const FORMAT_VERSION: u32 = 5;
/// Versions this build reads: 4 differs from 5 only in having no rectangle walls (so a build
/// that cannot read one refuses the file by its version); 3 differs from 4 only by a pair's
/// overlap in the contact histories, which is no longer kept (and is ignored when read).
pub const READABLE_VERSIONS: [u32; 3] = [3, 4, FORMAT_VERSION];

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
    if h.format != FORMAT || !READABLE_VERSIONS.contains(&h.format_version) {
        return Err(SimError::Io(format!(
            "{}: format '{}' version {} (written by graindem {}) is not readable by graindem {} (expects '{FORMAT}' version {READABLE_VERSIONS:?})",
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::PairHistory;

    #[test]
    fn a_version_3_pair_history_loads_without_its_overlap() {
        #[derive(Serialize)]
        struct Version3 {
            tangential: [f64; 3],
            overlap: f64,
        }
        let mut bytes = Vec::new();
        ciborium::into_writer(&Version3 { tangential: [1e-6, -2e-6, 3e-7], overlap: 4e-6 }, &mut bytes).unwrap();
        let h: PairHistory = ciborium::from_reader(&bytes[..]).unwrap();
        assert_eq!(h, PairHistory { tangential: [1e-6, -2e-6, 3e-7] });
    }

    #[test]
    fn other_versions_are_refused_naming_the_versions() {
        let dir = std::env::temp_dir().join(format!("graindem-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let sim = Simulation::new([0.0, 0.0, -9.81], 1).unwrap();
        for (version, readable) in [(3, true), (4, true), (FORMAT_VERSION, true), (2, false), (FORMAT_VERSION + 1, false)] {
            let path = dir.join(format!("v{version}.ckpt"));
            let ck = Checkpoint { format: FORMAT.into(), format_version: version, graindem_version: "0".into(), simulation: sim.clone() };
            let mut bytes = Vec::new();
            ciborium::into_writer(&ck, &mut bytes).unwrap();
            write_atomic(&path, &bytes).unwrap();
            match load(&path) {
                Ok(_) => assert!(readable, "version {version} loaded"),
                Err(e) => {
                    let msg = e.to_string();
                    assert!(!readable && msg.contains(&format!("version {version} ")) && msg.contains("[3, 4, 5]"), "{msg}");
                }
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

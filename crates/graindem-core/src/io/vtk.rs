//! ParaView output: one VTU file of spheres and one of wall surfaces per frame, and a `.pvd`
//! time index (rewritten atomically after every frame, so it is valid if the run stops).
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::PathBuf;

use super::checkpoint::write_atomic;
use crate::error::SimError;
use crate::simulation::Simulation;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VtkOutput {
    pub directory: PathBuf,
    pub prefix: String,
    /// Steps between frames.
    pub interval: u64,
    /// (time, particles file, walls file) of the frames written so far.
    pub frames: Vec<(f64, String, String)>,
    /// Side length of the square drawn for an infinite plane (m).
    pub plane_size: f64,
}

impl VtkOutput {
    pub fn new(directory: PathBuf, prefix: &str, interval: u64, plane_size: f64) -> Result<Self, SimError> {
        if interval == 0 {
            return Err(SimError::InvalidInput("vtk interval = 0 steps: must be at least 1".into()));
        }
        std::fs::create_dir_all(&directory).map_err(|e| SimError::Io(format!("{}: {e}", directory.display())))?;
        Ok(VtkOutput { directory, prefix: prefix.into(), interval, frames: Vec::new(), plane_size })
    }

    pub fn write_frame(&mut self, sim: &Simulation) -> Result<(), SimError> {
        let k = self.frames.len();
        let pname = format!("{}_particles_{k:06}.vtu", self.prefix);
        let wname = format!("{}_walls_{k:06}.vtu", self.prefix);
        write_atomic(&self.directory.join(&pname), particles_vtu(sim).as_bytes())?;
        write_atomic(&self.directory.join(&wname), walls_vtu(sim, self.plane_size).as_bytes())?;
        self.frames.push((sim.time, pname, wname));
        let mut pvd = String::from("<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n");
        for (t, p, w) in &self.frames {
            let _ = writeln!(pvd, "<DataSet timestep=\"{t:.9e}\" part=\"0\" file=\"{p}\"/>");
            let _ = writeln!(pvd, "<DataSet timestep=\"{t:.9e}\" part=\"1\" file=\"{w}\"/>");
        }
        pvd.push_str("</Collection>\n</VTKFile>\n");
        write_atomic(&self.directory.join(format!("{}.pvd", self.prefix)), pvd.as_bytes())
    }
}

fn data_array(out: &mut String, name: &str, kind: &str, ncomp: usize, values: impl Iterator<Item = String>) {
    let _ = writeln!(out, "<DataArray type=\"{kind}\" Name=\"{name}\" NumberOfComponents=\"{ncomp}\" format=\"ascii\">");
    for v in values {
        out.push_str(&v);
        out.push('\n');
    }
    out.push_str("</DataArray>\n");
}

fn v3(v: [f64; 3]) -> String {
    format!("{:e} {:e} {:e}", v[0], v[1], v[2])
}

fn particles_vtu(sim: &Simulation) -> String {
    let s = &sim.particles.spheres;
    let b = &sim.particles.bodies;
    let n = s.pos.len();
    let mut o = String::new();
    let _ = writeln!(o, "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">");
    let _ = writeln!(o, "<UnstructuredGrid>\n<Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">");
    o.push_str("<PointData Scalars=\"radius\">\n");
    let body = |i: usize| s.body[i] as usize;
    data_array(&mut o, "id", "Int64", 1, (0..n).map(|i| b.id[body(i)].to_string()));
    data_array(&mut o, "radius", "Float64", 1, s.radius.iter().map(|r| format!("{r:e}")));
    data_array(&mut o, "velocity", "Float64", 3, (0..n).map(|i| v3(b.vel[body(i)])));
    data_array(&mut o, "angular_velocity", "Float64", 3, (0..n).map(|i| v3(b.omega[body(i)])));
    // ParaView cannot colour by infinity: an unbreakable particle is written with −1.
    data_array(&mut o, "fracture_energy", "Float64", 1, (0..n).map(|i| {
        let e = b.fracture_energy[body(i)];
        format!("{:e}", if e.is_finite() { e } else { -1.0 })
    }));
    data_array(&mut o, "damage", "Float64", 1, (0..n).map(|i| format!("{:e}", b.damage[body(i)])));
    o.push_str("</PointData>\n<Points>\n");
    data_array(&mut o, "Points", "Float64", 3, s.pos.iter().map(|p| v3(*p)));
    o.push_str("</Points>\n<Cells>\n");
    data_array(&mut o, "connectivity", "Int64", 1, (0..n).map(|i| i.to_string()));
    data_array(&mut o, "offsets", "Int64", 1, (1..=n).map(|i| i.to_string()));
    data_array(&mut o, "types", "UInt8", 1, (0..n).map(|_| "1".to_string()));
    o.push_str("</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    o
}

fn walls_vtu(sim: &Simulation, plane_size: f64) -> String {
    let mut pts = Vec::new();
    let mut tris = Vec::new();
    let mut wall_of = Vec::new();
    for (wi, w) in sim.walls.iter().enumerate().filter(|(_, w)| w.enabled) {
        let (v, t) = w.surface(plane_size);
        let base = pts.len() as u32;
        pts.extend(v);
        for tr in t {
            tris.push([tr[0] + base, tr[1] + base, tr[2] + base]);
            wall_of.push(wi);
        }
    }
    let mut o = String::new();
    let _ = writeln!(o, "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"0.1\" byte_order=\"LittleEndian\">");
    let _ = writeln!(o, "<UnstructuredGrid>\n<Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">", pts.len(), tris.len());
    o.push_str("<CellData>\n");
    data_array(&mut o, "wall", "Int64", 1, wall_of.iter().map(|w| w.to_string()));
    o.push_str("</CellData>\n<Points>\n");
    data_array(&mut o, "Points", "Float64", 3, pts.iter().map(|p| v3(*p)));
    o.push_str("</Points>\n<Cells>\n");
    data_array(&mut o, "connectivity", "Int64", 1, tris.iter().map(|t| format!("{} {} {}", t[0], t[1], t[2])));
    data_array(&mut o, "offsets", "Int64", 1, (1..=tris.len()).map(|i| (3 * i).to_string()));
    data_array(&mut o, "types", "UInt8", 1, tris.iter().map(|_| "5".to_string()));
    o.push_str("</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    o
}

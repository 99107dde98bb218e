//! Output for ParaView (VTU frames and a PVD index) and portable checkpoints.
pub mod checkpoint;
pub mod vtk;

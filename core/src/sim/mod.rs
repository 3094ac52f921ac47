//! Simulation on MuJoCo 3.17 through `mujoco-rs` (native only, feature `mujoco`).

use std::path::Path;

pub use mujoco_rs::prelude::{MjData, MjModel};

use crate::{Error, Result};

/// The MuJoCo library version linked at run time (e.g. "3.17.0").
pub fn mujoco_version() -> String {
    mujoco_rs::mujoco_version().to_string()
}

/// Loads and compiles an MJCF file; the error names the file and MuJoCo's message.
pub fn load_mjcf(path: &Path) -> Result<MjModel> {
    if !path.is_file() {
        return Err(Error::io(path, std::io::Error::from(std::io::ErrorKind::NotFound)));
    }
    MjModel::from_xml(path).map_err(|e| Error::bad_file(path, format!("MuJoCo could not load the MJCF: {e}")))
}

/// Compiles an MJCF document held in memory.
pub fn load_mjcf_str(xml: &str) -> Result<MjModel> {
    MjModel::from_xml_string(xml).map_err(|e| Error::Sim(format!("MuJoCo could not load the MJCF: {e}")))
}

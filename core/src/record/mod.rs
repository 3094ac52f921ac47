//! Rerun recording: stream live runs to a viewer (connect to a running one, or spawn `rerun` bound
//! to 127.0.0.1, else fall back to an `.rrd` file), write recorded episodes to `.rrd` files, and
//! read `.rrd` files back (entity paths and row counts) with the SDK's own decoder.
//!
//! Entity paths (documented in docs/rerun.md), under an optional prefix:
//! - `world/bodies/<body>/<geom>`: static boxes, cylinders and ellipsoids in the body's frame;
//! - `world/bodies/<body>`: the body's transform per step;
//! - `action/{x,y,z}`, `gripper/command`: the action per step;
//! - `targets/<axis>`, `rewards/<axis>`: per-axis conditioning targets and rewards g_t (scalars);
//! - `camera/image`: a rendered image of the embedded 3D view; `events`: text log of task events.

mod episode;
mod read;
mod scene;
mod sink;

pub use episode::{EpisodeRewards, log_episode};
pub use read::{RrdSummary, read_rrd};
pub use sink::{DEFAULT_VIEWER_PORT, Sink, find_on_path, viewer_reachable};

use std::path::Path;

use crate::{Error, Result};

/// The application id under which every FPL recording is stored.
pub const APP_ID: &str = "fpl_workbench";

/// A Rerun recording stream and where it goes.
pub struct Recorder {
    stream: rerun::RecordingStream,
    sink: Sink,
    /// Prepended to every entity path (one episode among several in a file).
    prefix: String,
}

impl Recorder {
    /// Starts a recording that is saved to `path` (created or truncated).
    pub fn to_file(path: &Path) -> Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let stream = rerun::RecordingStreamBuilder::new(APP_ID)
            .save(path)
            .map_err(|e| Error::Record(format!("{}: cannot create .rrd file: {e}", path.display())))?;
        Ok(Self { stream, sink: Sink::File(path.to_path_buf()), prefix: String::new() })
    }

    /// Streams to the viewer listening on `url` (e.g. `rerun+http://127.0.0.1:9876/proxy`).
    pub fn connect(url: &str, spawned: bool) -> Result<Self> {
        let stream = rerun::RecordingStreamBuilder::new(APP_ID)
            .connect_grpc_opts(url)
            .map_err(|e| Error::Record(format!("cannot connect to the Rerun viewer at {url}: {e}")))?;
        Ok(Self { stream, sink: Sink::Viewer { url: url.to_owned(), spawned }, prefix: String::new() })
    }

    /// Where this recording goes.
    pub fn sink(&self) -> &Sink {
        &self.sink
    }

    /// Logs every later entity under `prefix` (e.g. `episodes/demo-000`).
    pub fn set_prefix(&mut self, prefix: &str) {
        prefix.trim_matches('/').clone_into(&mut self.prefix);
    }

    /// The underlying stream, for logging archetypes directly.
    pub fn stream(&self) -> &rerun::RecordingStream {
        &self.stream
    }

    /// The full entity path of `path` under the prefix.
    pub fn path(&self, path: &str) -> String {
        if self.prefix.is_empty() { path.to_owned() } else { format!("{}/{path}", self.prefix) }
    }

    /// Sets the `step` timeline for what is logged next.
    pub fn set_step(&self, step: i64) {
        self.stream.set_time_sequence("step", step);
    }

    /// Logs any archetype at `entity_path` (under the prefix).
    pub fn log(&self, entity_path: &str, what: &impl rerun::AsComponents) -> Result<()> {
        let path = self.path(entity_path);
        self.stream.log(path.as_str(), what).map_err(|e| Error::Record(format!("{path}: {e}")))
    }

    /// Logs a static archetype at `entity_path` (under the prefix).
    pub fn log_static(&self, entity_path: &str, what: &impl rerun::AsComponents) -> Result<()> {
        let path = self.path(entity_path);
        self.stream.log_static(path.as_str(), what).map_err(|e| Error::Record(format!("{path}: {e}")))
    }

    /// Logs a scalar value (one point of a time series) at `entity_path`.
    pub fn scalar(&self, entity_path: &str, value: f64) -> Result<()> {
        self.log(entity_path, &rerun::Scalars::single(value))
    }

    /// Logs an axis-aligned box of half-size `half_size_m` centred at `center_m` with rotation `quat_xyzw`.
    pub fn body_box(
        &self,
        entity_path: &str,
        center_m: [f32; 3],
        quat_xyzw: [f32; 4],
        half_size_m: [f32; 3],
    ) -> Result<()> {
        self.log(
            entity_path,
            &rerun::Boxes3D::from_centers_and_half_sizes([center_m], [half_size_m])
                .with_quaternions([rerun::Quaternion::from_xyzw(quat_xyzw)]),
        )
    }

    /// Logs one scalar per axis under `group/<axis>` (`targets`, `rewards`).
    pub fn axis_scalars(&self, group: &str, axes: &[String], values: &[f32]) -> Result<()> {
        for (axis, v) in axes.iter().zip(values) {
            self.scalar(&format!("{group}/{}", entity_name(axis)), f64::from(*v))?;
        }
        Ok(())
    }

    /// Logs an action `[x, y, z, grip]` as `action/{x,y,z}` and `gripper/command`.
    pub fn action(&self, action: &[f32]) -> Result<()> {
        for (name, v) in ["action/x", "action/y", "action/z", "gripper/command"].iter().zip(action) {
            self.scalar(name, f64::from(*v))?;
        }
        Ok(())
    }

    /// Logs an RGBA image (`width x height`, 4 bytes a pixel) at `camera/image`.
    pub fn image_rgba(&self, rgba: Vec<u8>, size_px: [u32; 2]) -> Result<()> {
        self.log("camera/image", &rerun::Image::from_rgba32(rgba, size_px))
    }

    /// Flushes everything logged so far to the sink and closes it.
    pub fn finish(self) -> Result<()> {
        self.stream.flush_blocking().map_err(|e| Error::Record(format!("flush failed: {e}")))
    }
}

/// A name usable as one entity path part: `right peg` -> `right_peg`.
pub fn entity_name(name: &str) -> String {
    let s: String = name.trim().chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '_' }).collect();
    if s.is_empty() { "_".into() } else { s }
}

//! Rerun recording: write episodes and live runs to a viewer or an `.rrd` file, and read `.rrd`
//! files back (entity paths and row counts) with the SDK's own decoder.

use std::collections::BTreeMap;
use std::path::Path;

use crate::{Error, Result};

/// The application id under which every FPL recording is stored.
pub const APP_ID: &str = "fpl_workbench";

/// A Rerun recording stream writing to an `.rrd` file (more sinks come with the steering view).
pub struct Recorder {
    stream: rerun::RecordingStream,
}

impl Recorder {
    /// Starts a recording that is saved to `path` (created or truncated).
    pub fn to_file(path: &Path) -> Result<Self> {
        let stream = rerun::RecordingStreamBuilder::new(APP_ID)
            .save(path)
            .map_err(|e| Error::Record(format!("{}: cannot create .rrd file: {e}", path.display())))?;
        Ok(Self { stream })
    }

    /// The underlying stream, for logging archetypes directly.
    pub fn stream(&self) -> &rerun::RecordingStream {
        &self.stream
    }

    /// Sets the `step` timeline for what is logged next.
    pub fn set_step(&self, step: i64) {
        self.stream.set_time_sequence("step", step);
    }

    /// Logs a scalar value (one point of a time series) at `entity_path`.
    pub fn scalar(&self, entity_path: &str, value: f64) -> Result<()> {
        self.stream
            .log(entity_path, &rerun::Scalars::single(value))
            .map_err(|e| Error::Record(format!("{entity_path}: {e}")))
    }

    /// Logs an axis-aligned box of half-size `half_size_m` centred at `center_m` with rotation `quat_xyzw`.
    pub fn body_box(
        &self,
        entity_path: &str,
        center_m: [f32; 3],
        quat_xyzw: [f32; 4],
        half_size_m: [f32; 3],
    ) -> Result<()> {
        self.stream
            .log(
                entity_path,
                &rerun::Boxes3D::from_centers_and_half_sizes([center_m], [half_size_m])
                    .with_quaternions([rerun::Quaternion::from_xyzw(quat_xyzw)]),
            )
            .map_err(|e| Error::Record(format!("{entity_path}: {e}")))
    }

    /// Flushes everything logged so far to the sink and closes it.
    pub fn finish(self) -> Result<()> {
        self.stream.flush_blocking().map_err(|e| Error::Record(format!("flush failed: {e}")))
    }
}

/// What an `.rrd` file holds: rows logged per entity path.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct RrdSummary {
    /// Entity path -> number of rows (log calls) stored for it.
    pub rows_per_entity: BTreeMap<String, usize>,
}

/// Reads an `.rrd` file with Rerun's decoder and counts rows per entity path.
pub fn read_rrd(path: &Path) -> Result<RrdSummary> {
    use rerun::external::re_log_encoding::DecoderApp;

    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut summary = RrdSummary::default();
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
        let msg = msg.map_err(|e| Error::bad_file(path, format!("not a readable .rrd file: {e}")))?;
        if let rerun::log::LogMsg::ArrowMsg(_, arrow) = msg {
            let chunk = rerun::log::Chunk::from_arrow_msg(&arrow)
                .map_err(|e| Error::bad_file(path, format!("bad chunk: {e}")))?;
            if chunk.is_static() || chunk.entity_path().to_string().starts_with("/__") {
                continue;
            }
            *summary.rows_per_entity.entry(chunk.entity_path().to_string()).or_default() += chunk.num_rows();
        }
    }
    Ok(summary)
}

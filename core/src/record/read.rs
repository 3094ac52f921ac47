//! Reading an `.rrd` file back with Rerun's own decoder: rows per entity path.

use std::collections::BTreeMap;
use std::path::Path;

use crate::{Error, Result};

/// What an `.rrd` file holds: rows logged per entity path.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct RrdSummary {
    /// Entity path -> number of rows (log calls) on a timeline stored for it.
    pub rows_per_entity: BTreeMap<String, usize>,
    /// Entity path -> number of static rows (e.g. the scene's geoms).
    pub static_rows_per_entity: BTreeMap<String, usize>,
}

impl RrdSummary {
    /// Rows of the entities whose path starts with `prefix`.
    pub fn rows_under(&self, prefix: &str) -> usize {
        self.rows_per_entity.iter().filter(|(p, _)| p.starts_with(prefix)).map(|(_, n)| n).sum()
    }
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
            let entity = chunk.entity_path().to_string();
            if entity.starts_with("/__") {
                continue;
            }
            let map =
                if chunk.is_static() { &mut summary.static_rows_per_entity } else { &mut summary.rows_per_entity };
            *map.entry(entity).or_default() += chunk.num_rows();
        }
    }
    Ok(summary)
}

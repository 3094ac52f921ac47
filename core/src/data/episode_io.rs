//! Episodes as safetensors files: three f32 tensors plus the metadata as JSON in the header.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::{Episode, EpisodeMeta};
use crate::{Error, Result};

const META_KEY: &str = "fpl_episode";

fn to_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Serialises an episode to safetensors bytes.
pub fn encode_episode(ep: &Episode) -> Result<Vec<u8>> {
    ep.check_shapes().map_err(|p| Error::episode(ep.meta.id.clone(), p))?;
    let m = &ep.meta;
    let obs = to_bytes(&ep.observations);
    let act = to_bytes(&ep.actions);
    let poses = to_bytes(&ep.poses);
    let bad = |e: safetensors::SafeTensorError| Error::encode(format!("episode {}", m.id), e);
    let tensors = vec![
        ("actions", TensorView::new(Dtype::F32, vec![m.len, m.action_dim], &act).map_err(bad)?),
        ("observations", TensorView::new(Dtype::F32, vec![m.len + 1, m.obs_dim], &obs).map_err(bad)?),
        ("poses", TensorView::new(Dtype::F32, vec![m.len + 1, m.n_bodies, 7], &poses).map_err(bad)?),
    ];
    let meta_json = serde_json::to_string(m).map_err(|e| Error::encode(format!("episode {}", m.id), e))?;
    let info = HashMap::from([(META_KEY.to_owned(), meta_json)]);
    safetensors::serialize(tensors, Some(info)).map_err(bad)
}

/// Parses safetensors bytes read from `path` (used in error messages) into an episode.
pub fn decode_episode(bytes: &[u8], path: &Path) -> Result<Episode> {
    let bad = |p: String| Error::bad_file(path, p);
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
    let meta_json = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get(META_KEY))
        .ok_or_else(|| bad(format!("no '{META_KEY}' metadata: not an FPL episode")))?;
    let meta: EpisodeMeta = serde_json::from_str(meta_json).map_err(|e| bad(format!("bad episode metadata: {e}")))?;
    let st = SafeTensors::deserialize(bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
    let read = |name: &str| -> Result<Vec<f32>> {
        let t = st.tensor(name).map_err(|e| bad(format!("tensor '{name}': {e}")))?;
        if t.dtype() != Dtype::F32 {
            return Err(bad(format!("tensor '{name}' is {:?}, expected F32", t.dtype())));
        }
        Ok(t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
    };
    let ep = Episode { observations: read("observations")?, actions: read("actions")?, poses: read("poses")?, meta };
    ep.check_shapes().map_err(bad)?;
    Ok(ep)
}

//! A trained reward model: network, weights and the statistics it needs, with batched scoring.

use std::collections::BTreeMap;

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};

use super::data::{CondKey, Sequences, TextTable};
use super::net::{AxisInput, Conditioning, NetConfig, RewardNet};
use crate::{Error, Result};

/// Everything needed to rebuild and apply a model (saved as `config.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardConfig {
    pub net: NetConfig,
    pub stride: usize,
    /// Policy axis names (index = head / score column).
    pub axes: Vec<String>,
    /// Observation normalisation.
    pub obs_mean: Vec<f32>,
    pub obs_std: Vec<f32>,
    /// Text embeddings of the axis names (text mode), so scoring needs no encoder.
    #[serde(default)]
    pub axis_embeddings: Vec<Vec<f32>>,
}

impl RewardConfig {
    /// The text embedding a text-mode model reads for the condition `c`.
    pub(crate) fn embedding<'a>(&'a self, c: &CondKey, text: &'a TextTable) -> Result<&'a [f32]> {
        match c {
            CondKey::Text(t) => text.get(t).ok_or_else(|| Error::Invalid(format!("no embedding for axis text '{t}'"))),
            CondKey::Axis(i) => {
                self.axis_embeddings.get(*i).ok_or_else(|| Error::Invalid(format!("no embedding for policy axis {i}")))
            }
        }
        .map(Vec::as_slice)
    }
}

/// Network plus weights.
pub struct RewardModel {
    pub config: RewardConfig,
    pub varmap: VarMap,
    net: RewardNet,
    device: Device,
}

impl RewardModel {
    /// A freshly initialised model.
    pub fn new(config: RewardConfig, seed: u64) -> Result<Self> {
        let device = Device::Cpu;
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &device);
        let net = RewardNet::new(&config.net, &vb)?;
        let m = Self { config, varmap, net, device };
        m.seeded_init(seed)?;
        Ok(m)
    }

    fn seeded_init(&self, seed: u64) -> Result<()> {
        crate::nnutil::seeded_init(&self.varmap, seed, 0x1417_0000, &self.device)
    }

    /// Rebuilds a model and loads weights saved with [`VarMap::save`].
    pub fn load(config: RewardConfig, weights: &std::path::Path) -> Result<Self> {
        let mut m = Self::new(config, 0)?;
        m.varmap.load(weights).map_err(|e| Error::bad_file(weights, format!("cannot load reward weights: {e}")))?;
        Ok(m)
    }

    /// The device tensors live on.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Per-step rewards and returns for `items` (episode, condition): g (U, T) masked, r (U,).
    pub fn forward(&self, seqs: &Sequences, items: &[(&str, &CondKey)], text: &TextTable) -> Result<(Tensor, Tensor)> {
        let ids: Vec<&str> = items.iter().map(|(e, _)| *e).collect();
        let (obs, mask) = seqs.batch(&ids, &self.device)?;
        let g = match self.config.net.conditioning {
            Conditioning::Text => {
                let mut e = Vec::with_capacity(items.len() * self.config.net.text_dim);
                for (_, c) in items {
                    e.extend_from_slice(self.config.embedding(c, text)?);
                }
                let e = Tensor::from_vec(e, (items.len(), self.config.net.text_dim), &self.device)?;
                self.net.per_step(&obs, &AxisInput::Text(&e))?
            }
            Conditioning::Heads => {
                let idx: Vec<u32> = items
                    .iter()
                    .map(|(_, c)| match c {
                        CondKey::Axis(i) => Ok(*i as u32),
                        CondKey::Text(t) => {
                            Err(Error::Invalid(format!("a heads model cannot score the free text '{t}'")))
                        }
                    })
                    .collect::<Result<_>>()?;
                let idx = Tensor::from_vec(idx, items.len(), &self.device)?;
                self.net.per_step(&obs, &AxisInput::Heads(&idx))?
            }
        };
        let g = (g * mask)?;
        let r = g.sum(1)?;
        Ok((g, r))
    }

    /// Per-step curves (length = tokens of each episode) and returns for `episodes` under `cond`.
    pub fn curves(
        &self,
        seqs: &Sequences,
        episodes: &[&str],
        cond: &CondKey,
        text: &TextTable,
    ) -> Result<Vec<(Vec<f32>, f32)>> {
        let mut out = Vec::with_capacity(episodes.len());
        for chunk in episodes.chunks(16) {
            let items: Vec<(&str, &CondKey)> = chunk.iter().map(|e| (*e, cond)).collect();
            let (g, r) = self.forward(seqs, &items, text)?;
            let g = g.to_vec2::<f32>()?;
            let r = r.to_vec1::<f32>()?;
            for ((id, gi), ri) in chunk.iter().zip(g).zip(r) {
                let n = seqs.len_of(id);
                out.push((gi[..n].to_vec(), ri));
            }
        }
        Ok(out)
    }

    /// Snapshot of every weight (for keeping the best checkpoint).
    pub fn snapshot(&self) -> Result<BTreeMap<String, Tensor>> {
        crate::nnutil::snapshot(&self.varmap)
    }

    /// Restores a snapshot.
    pub fn restore(&self, snap: &BTreeMap<String, Tensor>) -> Result<()> {
        crate::nnutil::restore(&self.varmap, snap)
    }
}

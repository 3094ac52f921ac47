//! A trained reward model: network, weights and the statistics it needs, with batched scoring.

use serde::{Deserialize, Serialize};

use super::data::{CondKey, Sequences, TextTable};
use super::net::{NetConfig, RewardNet};
use crate::nn::Params;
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
        let e = match c {
            CondKey::Text(t) => {
                text.get(t).ok_or_else(|| Error::model("reward model", format!("no embedding for axis text '{t}'")))
            }
            CondKey::Axis(i) => self
                .axis_embeddings
                .get(*i)
                .ok_or_else(|| Error::model("reward model", format!("no embedding for policy axis {i}"))),
        }?;
        if e.len() != self.net.text_dim {
            return Err(Error::model(
                "reward model",
                format!("the embedding of {c:?} has {} values; the model reads {}", e.len(), self.net.text_dim),
            ));
        }
        Ok(e)
    }

    /// The policy-axis head a heads-mode model reads for the condition `c`.
    pub(crate) fn head_of(&self, c: &CondKey) -> Result<usize> {
        match c {
            CondKey::Axis(i) if *i < self.net.n_axes => Ok(*i),
            CondKey::Axis(i) => Err(Error::model("reward model", format!("no head for policy axis {i}"))),
            CondKey::Text(t) => {
                Err(Error::model("reward model", format!("a heads model cannot score the free text '{t}'")))
            }
        }
    }

    /// Why the sizes cannot make a network, if they cannot (a config.json written by hand, say).
    fn check(&self) -> Result<()> {
        let n = &self.net;
        let bad = |p: String| Err(Error::model("reward model", p));
        if n.d_model == 0 || n.n_heads == 0 || !n.d_model.is_multiple_of(n.n_heads) {
            return bad(format!("d_model {} does not split into {} heads", n.d_model, n.n_heads));
        }
        if n.obs_dim == 0 || n.d_ff == 0 {
            return bad("token width and feed-forward width must be positive".into());
        }
        // Caps far above any trained model, so a damaged config cannot ask for terabytes.
        for (name, v, cap) in [
            ("d_model", n.d_model, 4096),
            ("d_ff", n.d_ff, 16384),
            ("n_layers", n.n_layers, 64),
            ("n_heads", n.n_heads, 256),
            ("token width", n.obs_dim, 2 * crate::data::MAX_DIM + 1),
            ("n_axes", n.n_axes, 4096),
            ("text_dim", n.text_dim, 4096),
            ("stride", self.stride, 4096),
        ] {
            if v > cap {
                return bad(format!("{name} {v} is over the limit of {cap}"));
            }
        }
        if self.stride == 0 || n.window == Some(0) {
            return bad("the stride and the attention window must be at least 1".into());
        }
        if n.n_axes != self.axes.len() {
            return bad(format!("{} axes named for {} heads", self.axes.len(), n.n_axes));
        }
        let d = self.obs_mean.len();
        if self.obs_std.len() != d || super::data::token_width(d) != n.obs_dim {
            return bad(format!(
                "obs_mean ({d}) and obs_std ({}) do not fit tokens of width {}",
                self.obs_std.len(),
                n.obs_dim
            ));
        }
        if self.obs_mean.iter().any(|v| !v.is_finite()) || self.obs_std.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return bad("obs_mean must be finite and obs_std finite and positive".into());
        }
        if n.conditioning == super::net::Conditioning::Text
            && !self.axis_embeddings.is_empty()
            && (self.axis_embeddings.len() != n.n_axes || self.axis_embeddings.iter().any(|e| e.len() != n.text_dim))
        {
            return bad(format!("axis_embeddings must be {} embeddings of {} values", n.n_axes, n.text_dim));
        }
        Ok(())
    }
}

/// Network plus weights.
pub struct RewardModel {
    pub config: RewardConfig,
    net: RewardNet,
    params: Params,
}

impl RewardModel {
    /// A freshly initialised model (seeded: the same seed gives the same weights).
    pub fn new(config: RewardConfig, seed: u64) -> Result<Self> {
        config.check()?;
        let mut params = Params::new();
        let net = RewardNet::new(&config.net, &mut params);
        params.init(seed, 0x1417_0000);
        Ok(Self { config, net, params })
    }

    /// Rebuilds a model and loads its weights from a safetensors file.
    pub fn load(config: RewardConfig, weights: &std::path::Path) -> Result<Self> {
        let mut m = Self::new(config, 0)?;
        m.params.load(weights)?;
        Ok(m)
    }

    /// Saves the weights as safetensors (durably: see [`Params::save`]).
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        self.params.save(path)
    }

    /// The network's declaration.
    pub fn net(&self) -> &RewardNet {
        &self.net
    }

    /// The weights.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Replaces the weights (a trained or best checkpoint), laid out as the network's.
    pub fn set_params(&mut self, p: &Params) -> Result<()> {
        self.params.set_values(p.values())
    }

    /// Number of weight values.
    pub fn param_count(&self) -> usize {
        self.params.count()
    }

    /// Per-step curves (length = tokens of each episode) and returns for `episodes` under `cond`.
    pub fn curves(
        &self,
        seqs: &Sequences,
        episodes: &[&str],
        cond: &CondKey,
        text: &TextTable,
    ) -> Result<Vec<(Vec<f32>, f32)>> {
        let items: Vec<(&str, &CondKey)> = episodes.iter().map(|e| (*e, cond)).collect();
        let phi = super::step::head_values(self, seqs, &items, text)?;
        Ok(phi
            .iter()
            .map(|p| {
                let g = super::net::per_step(p);
                let r = g.iter().sum();
                (g, r)
            })
            .collect())
    }
}

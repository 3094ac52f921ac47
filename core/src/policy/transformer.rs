//! The reference code's policy network (fpl-reference-code-facts.md section 6), built from the
//! layers of `crate::nn` only: a pre-norm causal transformer decoder over the chunk's action
//! tokens that cross-attends to conditioning tokens [time, frame_1, .., frame_n].
//!
//! - Conditioning tokens: the flow time's sinusoidal embedding, and per observation frame a
//!   linear map of [frame and clock, z] (the reference appends z to every frame);
//!   a learned position embedding, then a per-token MLP (GELU; the reference uses Mish).
//! - Action tokens: a linear map of each step's action plus a learned position embedding.
//! - Each layer: causal self-attention, cross-attention (action i sees conditioning token j when
//!   j <= i + 1, the reference's memory mask), a feed-forward block; pre-norm residuals.
//! - Output: layer norm and a linear map back to each step's action.

use serde::{Deserialize, Serialize};

use super::net::{FlowInputs, FlowNetConfig};
use crate::Result;
use crate::nn::{
    Add, Attention, AttnMask, Columns, Concat, Gelu, LayerNorm, Linear, Ops, Params, Position, Reshape, SinCos, Stack,
};

/// Sizes of the transformer policy.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TransformerConfig {
    pub d_model: usize,
    pub heads: usize,
    pub d_ff: usize,
    pub layers: usize,
}

impl Default for TransformerConfig {
    /// The reference's: d 256, 4 heads, feed-forward 1024, 8 layers.
    fn default() -> Self {
        Self { d_model: 256, heads: 4, d_ff: 1024, layers: 8 }
    }
}

struct DecoderLayer {
    ln1: LayerNorm,
    sa_q: Linear,
    sa_k: Linear,
    sa_v: Linear,
    sa_o: Linear,
    ln2: LayerNorm,
    ca_q: Linear,
    ca_k: Linear,
    ca_v: Linear,
    ca_o: Linear,
    ln3: LayerNorm,
    ff1: Linear,
    ff2: Linear,
}

impl DecoderLayer {
    fn new(p: &mut Params, name: &str, t: &TransformerConfig) -> Self {
        let d = t.d_model;
        let lin = |p: &mut Params, part: &str, i, o| Linear::new(p, &format!("{name}.{part}"), i, o);
        Self {
            ln1: LayerNorm::new(p, &format!("{name}.ln1"), d),
            sa_q: lin(p, "sa_q", d, d),
            sa_k: lin(p, "sa_k", d, d),
            sa_v: lin(p, "sa_v", d, d),
            sa_o: lin(p, "sa_o", d, d),
            ln2: LayerNorm::new(p, &format!("{name}.ln2"), d),
            ca_q: lin(p, "ca_q", d, d),
            ca_k: lin(p, "ca_k", d, d),
            ca_v: lin(p, "ca_v", d, d),
            ca_o: lin(p, "ca_o", d, d),
            ln3: LayerNorm::new(p, &format!("{name}.ln3"), d),
            ff1: lin(p, "ff1", d, t.d_ff),
            ff2: lin(p, "ff2", t.d_ff, d),
        }
    }
}

/// The transformer policy's layers (weights in a [`Params`]).
pub struct FlowTransformer {
    cfg: FlowNetConfig,
    t: TransformerConfig,
    time: SinCos,
    obs_in: Linear,
    mem_pos: Position,
    mem_ff1: Linear,
    mem_ff2: Linear,
    act_in: Linear,
    act_pos: Position,
    layers: Vec<DecoderLayer>,
    ln_f: LayerNorm,
    out: Linear,
}

impl FlowTransformer {
    /// Declares the layers in `p`.
    pub fn new(cfg: &FlowNetConfig, t: &TransformerConfig, p: &mut Params) -> Self {
        let d = t.d_model;
        let frame = cfg.obs_dim + cfg.extra_obs;
        let extras = cfg.obs_width() - frame * cfg.n_obs;
        let tokens = 1 + cfg.n_obs;
        Self {
            cfg: cfg.clone(),
            t: t.clone(),
            time: SinCos::new(d),
            obs_in: Linear::new(p, "obs_in", frame + extras + cfg.cond_dim, d),
            mem_pos: Position::new(p, "mem_pos", tokens, d),
            mem_ff1: Linear::new(p, "mem_ff1", d, t.d_ff),
            mem_ff2: Linear::new(p, "mem_ff2", t.d_ff, d),
            act_in: Linear::new(p, "act_in", cfg.action_dim, d),
            act_pos: Position::new(p, "act_pos", cfg.horizon, d),
            layers: (0..t.layers).map(|l| DecoderLayer::new(p, &format!("layer{l}"), t)).collect(),
            ln_f: LayerNorm::new(p, "ln_f", d),
            out: Linear::new(p, "out", d, cfg.action_dim),
        }
    }

    /// The network's output for a batch of `n` rows (see [`FlowInputs`]).
    pub fn forward<O: Ops>(&self, o: &mut O, i: &FlowInputs<O::V>, n: usize) -> Result<O::V> {
        let cfg = &self.cfg;
        let (h, heads) = (cfg.horizon, self.t.heads);
        let frame = cfg.obs_dim + cfg.extra_obs;
        let extras = cfg.obs_width() - frame * cfg.n_obs;
        // Conditioning tokens [time, frame_1, .., frame_n] of every row.
        let mut mem_parts = vec![o.apply(self.time.clone(), &[&i.t])?];
        let extra = if extras > 0 {
            Some(o.apply(Columns { start: frame * cfg.n_obs, len: extras }, &[&i.obs])?)
        } else {
            None
        };
        for k in 0..cfg.n_obs {
            let f = o.apply(Columns { start: k * frame, len: frame }, &[&i.obs])?;
            let mut parts = vec![&f];
            parts.extend(extra.as_ref());
            parts.extend(i.z.as_ref());
            let tok = if parts.len() > 1 { o.apply(Concat, &parts)? } else { f.clone() };
            mem_parts.push(o.apply(self.obs_in, &[&tok])?);
        }
        let refs: Vec<&O::V> = mem_parts.iter().collect();
        let mem = o.apply(Stack { n }, &refs)?;
        let mem = o.apply(self.mem_pos, &[&mem])?;
        let m = o.apply(self.mem_ff1, &[&mem])?;
        let m = o.apply(Gelu, &[&m])?;
        let mem = o.apply(self.mem_ff2, &[&m])?;
        let tk = 1 + cfg.n_obs;
        // Action tokens.
        let a = o.apply(Reshape { cols: cfg.action_dim }, &[&i.x])?;
        let a = o.apply(self.act_in, &[&a])?;
        let mut x = o.apply(self.act_pos, &[&a])?;
        for l in &self.layers {
            let y = o.apply(l.ln1, &[&x])?;
            let (q, k, v) = (o.apply(l.sa_q, &[&y])?, o.apply(l.sa_k, &[&y])?, o.apply(l.sa_v, &[&y])?);
            let att = o.apply(Attention::equal(heads, h, h, AttnMask::Causal), &[&q, &k, &v])?;
            let att = o.apply(l.sa_o, &[&att])?;
            x = o.apply(Add, &[&x, &att])?;
            let y = o.apply(l.ln2, &[&x])?;
            let (q, k, v) = (o.apply(l.ca_q, &[&y])?, o.apply(l.ca_k, &[&mem])?, o.apply(l.ca_v, &[&mem])?);
            let att = o.apply(Attention::equal(heads, h, tk, AttnMask::Memory), &[&q, &k, &v])?;
            let att = o.apply(l.ca_o, &[&att])?;
            x = o.apply(Add, &[&x, &att])?;
            let y = o.apply(l.ln3, &[&x])?;
            let f = o.apply(l.ff1, &[&y])?;
            let f = o.apply(Gelu, &[&f])?;
            let f = o.apply(l.ff2, &[&f])?;
            x = o.apply(Add, &[&x, &f])?;
        }
        let y = o.apply(self.ln_f, &[&x])?;
        let y = o.apply(self.out, &[&y])?;
        o.apply(Reshape { cols: cfg.chunk_dim() }, &[&y])
    }
}

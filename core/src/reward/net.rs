//! g(o_1..i, l): a small causal transformer over the strided observation history, conditioned on
//! the axis, with a linear head read at every step. r(tau | l) = sum_i g_i (paper Eq. 3), where
//! g_i is the step's increase of the head's value (see `per_step`).
//!
//! Conditioning (one interface, two modes): in text mode the axis text's MiniLM embedding is
//! projected to a token prepended to the sequence (every step can attend to it), added to every
//! step's input, and mapped to the read-out head's weights (so nearby phrasings read out alike);
//! in heads mode the token is a learned embedding per policy axis and the read-out head is per
//! axis too (the paper's simulation setting).

use candle_core::{Device, Tensor};
use candle_nn::{Embedding, Linear, Module, VarBuilder, embedding, linear};
use serde::{Deserialize, Serialize};

use super::attention::MaskedAttention;
use crate::Result;
use crate::nn::LayerNormOp;

/// How the model is told which axis to score.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Conditioning {
    /// The MiniLM embedding of the axis text (any phrasing works).
    Text,
    /// One learned token and head per policy axis.
    Heads,
}

/// Architecture sizes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetConfig {
    /// Width of an input token (observation plus time feature).
    pub obs_dim: usize,
    pub d_model: usize,
    pub n_layers: usize,
    pub n_heads: usize,
    pub d_ff: usize,
    pub conditioning: Conditioning,
    /// Number of policy axes (heads mode).
    pub n_axes: usize,
    /// Size of the text embedding (text mode).
    pub text_dim: usize,
    /// How many earlier steps each step attends to (None: the whole prefix). The axis token is
    /// always visible.
    #[serde(default)]
    pub window: Option<usize>,
}

/// What selects the axis for each sequence of a batch.
pub enum AxisInput<'a> {
    /// (N, text_dim) unit-norm text embeddings.
    Text(&'a Tensor),
    /// (N,) u32 policy-axis indices.
    Heads(&'a Tensor),
}

struct Norm {
    w: Tensor,
    b: Tensor,
}

impl Norm {
    fn new(d: usize, vb: &VarBuilder<'_>) -> Result<Self> {
        Ok(Self {
            w: vb.get_with_hints(d, "weight", candle_nn::Init::Const(1.0))?,
            b: vb.get_with_hints(d, "bias", candle_nn::Init::Const(0.0))?,
        })
    }

    /// Layer norm over the last dimension (one fused op with its backward pass).
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.contiguous()?.apply_op3(&self.w, &self.b, LayerNormOp)?)
    }
}

struct Block {
    ln1: Norm,
    qkv: Linear,
    proj: Linear,
    ln2: Norm,
    ff1: Linear,
    ff2: Linear,
    n_heads: usize,
}

impl Block {
    fn new(cfg: &NetConfig, vb: &VarBuilder<'_>) -> Result<Self> {
        let d = cfg.d_model;
        Ok(Self {
            ln1: Norm::new(d, &vb.pp("ln1"))?,
            qkv: linear(d, 3 * d, vb.pp("qkv"))?,
            proj: linear(d, d, vb.pp("proj"))?,
            ln2: Norm::new(d, &vb.pp("ln2"))?,
            ff1: linear(d, cfg.d_ff, vb.pp("ff1"))?,
            ff2: linear(cfg.d_ff, d, vb.pp("ff2"))?,
            n_heads: cfg.n_heads,
        })
    }

    /// `x`: (N, T, d); step i sees the axis token and the steps i - window..=i.
    fn forward(&self, x: &Tensor, window: Option<usize>) -> Result<Tensor> {
        let (n, t, d) = x.dims3()?;
        let hd = d / self.n_heads;
        let qkv = self.qkv.forward(&self.ln1.forward(x)?)?.reshape((n, t, 3, self.n_heads, hd))?;
        let q = qkv.narrow(2, 0, 1)?.squeeze(2)?.transpose(1, 2)?.contiguous()?; // (N, H, T, hd)
        let k = qkv.narrow(2, 1, 1)?.squeeze(2)?.transpose(1, 2)?.contiguous()?;
        let v = qkv.narrow(2, 2, 1)?.squeeze(2)?.transpose(1, 2)?.contiguous()?;
        let y = q.apply_op3(&k, &v, MaskedAttention { window })?.transpose(1, 2)?.reshape((n, t, d))?;
        let x = (x + self.proj.forward(&y)?)?;
        let h = self.ff2.forward(&self.ff1.forward(&self.ln2.forward(&x)?)?.relu()?)?;
        Ok((x + h)?)
    }
}

/// The per-step reward network.
pub struct RewardNet {
    cfg: NetConfig,
    obs_in: Linear,
    text_in: Option<Linear>,
    axis_tok: Option<Embedding>,
    blocks: Vec<Block>,
    ln_f: Norm,
    /// Text mode: the read-out weights are generated from the axis text embedding.
    text_head: Option<Linear>,
    head_w: Option<Embedding>,
    head_b: Option<Embedding>,
}

impl RewardNet {
    /// Builds the network's layers under `vb`.
    pub fn new(cfg: &NetConfig, vb: &VarBuilder<'_>) -> Result<Self> {
        let d = cfg.d_model;
        let text = cfg.conditioning == Conditioning::Text;
        let blocks =
            (0..cfg.n_layers).map(|i| Block::new(cfg, &vb.pp(format!("block{i}")))).collect::<Result<Vec<_>>>()?;
        Ok(Self {
            cfg: cfg.clone(),
            obs_in: linear(cfg.obs_dim, d, vb.pp("obs_in"))?,
            text_in: if text { Some(linear(cfg.text_dim, d, vb.pp("text_in"))?) } else { None },
            axis_tok: if text { None } else { Some(embedding(cfg.n_axes, d, vb.pp("axis_tok"))?) },
            blocks,
            ln_f: Norm::new(d, &vb.pp("ln_f"))?,
            text_head: if text { Some(linear(cfg.text_dim, d + 1, vb.pp("text_head"))?) } else { None },
            head_w: if text { None } else { Some(embedding(cfg.n_axes, d, vb.pp("head_w"))?) },
            head_b: if text { None } else { Some(embedding(cfg.n_axes, 1, vb.pp("head_b"))?) },
        })
    }

    /// Per-step rewards g: (N, T) for observations `obs` (N, T, obs_dim), normalised, and the axes.
    pub fn per_step(&self, obs: &Tensor, axis: &AxisInput<'_>) -> Result<Tensor> {
        let (n, t, _) = obs.dims3()?;
        let d = self.cfg.d_model;
        let dev = obs.device();
        let cond = match (axis, &self.text_in, &self.axis_tok) {
            (AxisInput::Text(e), Some(p), _) => p.forward(e)?,
            (AxisInput::Heads(idx), _, Some(tok)) => tok.forward(idx)?,
            _ => return Err(crate::Error::Invalid("axis input does not match the model's conditioning mode".into())),
        }; // (N, d)
        let x = self.obs_in.forward(obs)?.broadcast_add(&sinusoid(t, d, dev)?)?.broadcast_add(&cond.unsqueeze(1)?)?;
        let mut h = Tensor::cat(&[&cond.unsqueeze(1)?, &x], 1)?; // (N, T+1, d)
        for b in &self.blocks {
            h = b.forward(&h, self.cfg.window)?;
        }
        let h = self.ln_f.forward(&h.narrow(1, 1, t)?)?; // (N, T, d)
        let g = match (axis, &self.text_head, &self.head_w, &self.head_b) {
            (AxisInput::Text(e), Some(head), _, _) => {
                let wb = head.forward(e)?; // (N, d + 1): per-sequence read-out weights and bias
                let w = wb.narrow(1, 0, d)?.unsqueeze(1)?;
                h.broadcast_mul(&w)?.sum(2)?.broadcast_add(&wb.narrow(1, d, 1)?)?
            }
            (AxisInput::Heads(idx), _, Some(w), Some(b)) => {
                let w = w.forward(idx)?.unsqueeze(1)?; // (N, 1, d)
                h.broadcast_mul(&w)?.sum(2)?.broadcast_add(&b.forward(idx)?)? // (N, T)
            }
            _ => return Err(crate::Error::Invalid("axis input does not match the model's conditioning mode".into())),
        };
        // The head reads a potential phi_i of the prefix o_1..i; the per-step reward is its
        // increase, g_i = phi_i - phi_(i-1), and g_1 = 0. r = sum_i g_i is then phi_T - phi_1:
        // a prefix's reward cannot grow just by being longer, the shortcut a plain per-step head
        // learns whenever one kind of episode is longer, and credit lands where the state changes.
        let prev = Tensor::cat(&[&g.narrow(1, 0, 1)?, &g.narrow(1, 0, t - 1)?], 1)?;
        let g = (g - prev)?;
        debug_assert_eq!(g.dims(), [n, t]);
        Ok(g)
    }
}

/// Sinusoidal positions (T, d).
fn sinusoid(t: usize, d: usize, dev: &Device) -> Result<Tensor> {
    Ok(Tensor::from_vec(sinusoid_values(t, d), (t, d), dev)?)
}

/// The values of [`sinusoid`], row-major.
pub(super) fn sinusoid_values(t: usize, d: usize) -> Vec<f32> {
    let mut v = vec![0f32; t * d];
    for pos in 0..t {
        for i in 0..d / 2 {
            let freq = (-(2.0 * i as f64 / d as f64) * 10000f64.ln()).exp();
            let a = pos as f64 * freq;
            v[pos * d + 2 * i] = a.sin() as f32;
            v[pos * d + 2 * i + 1] = a.cos() as f32;
        }
    }
    v
}

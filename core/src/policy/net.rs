//! The network of the flow-matching policy: an MLP with FiLM conditioning.
//!
//! Input: the noisy action chunk x_t (horizon x action_dim, normalised), the two observation
//! frames (normalised), a sinusoidal embedding of t and the conditioning vector z (standardised
//! per-axis rewards). A context encoder maps [obs, t, z] to a vector e; the first layer reads
//! [x_t, obs, t, z], and every hidden layer is `gelu(W_k h * (1 + gamma_k(e)) + beta_k(e))`, so
//! the conditioning scales and shifts every layer rather than being one more input column the
//! network may learn to ignore.
//!
//! There is no layer normalisation: with it (pre-norm residual blocks) the network could not
//! even fit three demonstrations (the per-sample rescaling by a norm dominated by the noise
//! half of the input scrambles the observation's signal); the plain layers fit them.

use candle_core::{D, Tensor};
use candle_nn::{Linear, Module, VarBuilder, linear};
use serde::{Deserialize, Serialize};

use crate::Result;

/// Architecture sizes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlowNetConfig {
    pub obs_dim: usize,
    /// Observation frames given to the policy.
    pub n_obs: usize,
    pub action_dim: usize,
    /// Actions predicted per chunk.
    pub horizon: usize,
    /// Size of the conditioning vector (0: unconditioned).
    pub cond_dim: usize,
    pub width: usize,
    pub ctx_width: usize,
    pub n_blocks: usize,
    /// Size of the sinusoidal embedding of t.
    pub time_dim: usize,
    /// Values appended to each frame by the normaliser (anchor differences).
    #[serde(default)]
    pub extra_obs: usize,
    /// Whether the episode's control step is an input (the episode clock).
    #[serde(default)]
    pub clock: bool,
    /// Lags of the motion-history inputs (see `data::Inputs`).
    #[serde(default)]
    pub history: Vec<usize>,
    /// The clock input is the grip timer (see `data::Inputs::grip_timer`), not the episode step.
    #[serde(default)]
    pub grip_timer: bool,
    /// What the network outputs; the velocity follows from it.
    #[serde(default)]
    pub predict: Prediction,
}

/// The network's output, from which the flow's velocity noise - a is formed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Prediction {
    /// The clean action chunk a-hat; velocity = (x_t - a-hat) / t. Trained with the velocity MSE
    /// weighted by t^2, which is the MSE on a-hat.
    #[default]
    Action,
    /// The velocity itself (plain flow matching).
    Velocity,
}

impl FlowNetConfig {
    /// Width of the observation input (frames, motion history, clock).
    pub fn obs_width(&self) -> usize {
        (self.obs_dim + self.extra_obs) * self.n_obs + 3 * self.history.len() + usize::from(self.clock)
    }

    /// Frames a caller keeps and hands to `FlowPolicy::sample_chunk` (oldest first).
    pub fn frames_needed(&self) -> usize {
        super::data::frames_needed(self.n_obs, &self.history)
    }

    /// Width of the flattened action chunk.
    pub fn chunk_dim(&self) -> usize {
        self.horizon * self.action_dim
    }
}

/// The network (weights live in the caller's `VarMap`).
pub struct FlowNet {
    cfg: FlowNetConfig,
    ctx1: Linear,
    ctx2: Linear,
    film: Linear,
    input: Linear,
    blocks: Vec<Linear>,
    out: Linear,
}

impl FlowNet {
    /// Builds the layers under `vb`.
    pub fn new(cfg: &FlowNetConfig, vb: &VarBuilder<'_>) -> Result<Self> {
        let ctx_in = cfg.obs_width() + cfg.time_dim + cfg.cond_dim;
        let ctx1 = linear(ctx_in, cfg.ctx_width, vb.pp("ctx1"))?;
        let ctx2 = linear(cfg.ctx_width, cfg.ctx_width, vb.pp("ctx2"))?;
        let film = linear(cfg.ctx_width, 2 * cfg.width * cfg.n_blocks, vb.pp("film"))?;
        let input = linear(cfg.chunk_dim() + ctx_in, cfg.width, vb.pp("input"))?;
        let blocks = (0..cfg.n_blocks)
            .map(|k| Ok(linear(cfg.width, cfg.width, vb.pp(format!("block{k}")))?))
            .collect::<Result<Vec<_>>>()?;
        let out = linear(cfg.width, cfg.chunk_dim(), vb.pp("out"))?;
        Ok(Self { cfg: cfg.clone(), ctx1, ctx2, film, input, blocks, out })
    }

    /// Velocity for x (B, chunk), t (B, 1), obs (B, n_obs * obs_dim), z (B, cond_dim or 0).
    pub fn forward(&self, x: &Tensor, t: &Tensor, obs: &Tensor, z: Option<&Tensor>) -> Result<Tensor> {
        let temb = time_embedding(t, self.cfg.time_dim)?;
        let ctx_in = match z {
            Some(z) if self.cfg.cond_dim > 0 => Tensor::cat(&[obs, &temb, z], 1)?,
            _ => Tensor::cat(&[obs, &temb], 1)?,
        };
        let e = self.ctx2.forward(&self.ctx1.forward(&ctx_in)?.gelu()?)?.gelu()?;
        let film = self.film.forward(&e)?;
        let mut h = self.input.forward(&Tensor::cat(&[x, &ctx_in], 1)?)?.gelu()?;
        let w = self.cfg.width;
        for (k, b) in self.blocks.iter().enumerate() {
            let gamma = film.narrow(1, 2 * k * w, w)?;
            let beta = film.narrow(1, (2 * k + 1) * w, w)?;
            h = b.forward(&h)?.broadcast_mul(&(gamma + 1.0)?)?.broadcast_add(&beta)?.gelu()?;
        }
        Ok(self.out.forward(&h)?)
    }
}

/// [sin(t * f_k), cos(t * f_k)] with frequencies from 1 to 1000 (t in [0, 1]).
fn time_embedding(t: &Tensor, dim: usize) -> Result<Tensor> {
    let half = dim / 2;
    let freqs: Vec<f32> = (0..half).map(|k| (1000f32.ln() * k as f32 / (half.max(2) - 1) as f32).exp()).collect();
    let f = Tensor::from_vec(freqs, (1, half), t.device())?;
    let arg = t.broadcast_mul(&f)?;
    Ok(Tensor::cat(&[arg.sin()?, arg.cos()?], D::Minus1)?)
}

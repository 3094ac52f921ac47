//! The network of the flow-matching policy: an MLP with FiLM conditioning.
//!
//! Input: the noisy action chunk x_t (horizon x action_dim, normalised), the two observation
//! frames (normalised), a sinusoidal embedding of t and the conditioning vector z (standardised
//! per-axis rewards). A context encoder maps [obs, t, z] to a vector e; the first layer reads
//! [x_t, obs, t, z], and every hidden layer is `gelu(W_k h * (1 + gamma_k(e)) + beta_k(e))`, so
//! the conditioning scales and shifts every layer rather than being one more input column the
//! network may learn to ignore.
//!
//! The network is declared once ([`FlowNet::new`] over a [`Params`] registry, the forward pass
//! once over [`Ops`]); training runs it on a recording tape, inference on a plain one, and the
//! tests on candle tensors.
//!
//! There is no layer normalisation: with it (pre-norm residual blocks) the network could not
//! even fit three demonstrations (the per-sample rescaling by a norm dominated by the noise
//! half of the input scrambles the observation's signal); the plain layers fit them.

use serde::{Deserialize, Serialize};

use super::transformer::{FlowTransformer, TransformerConfig};
use crate::Result;
use crate::nn::{Concat, FilmGelu, Gelu, Linear, Ops, Params, SinCos};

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
    /// The clock input is the grip timer (see `data::Inputs::grip_timer`), not the episode step.
    #[serde(default)]
    pub grip_timer: bool,
    /// Which network: the FiLM MLP (`width`, `ctx_width`, `n_blocks`) or the transformer.
    #[serde(default)]
    pub arch: Arch,
}

/// The policy network's architecture.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Arch {
    /// The MLP with FiLM conditioning ([`FlowNet`]).
    #[default]
    Mlp,
    /// The reference code's transformer decoder ([`FlowTransformer`]).
    Transformer(TransformerConfig),
}

impl Arch {
    /// The name `fpl policy train --net` takes.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Mlp => "mlp",
            Self::Transformer(_) => "transformer",
        }
    }
}

impl FlowNetConfig {
    /// Width of the observation input (frames, clock).
    pub fn obs_width(&self) -> usize {
        (self.obs_dim + self.extra_obs) * self.n_obs + usize::from(self.clock)
    }

    /// Frames a caller keeps and hands to `FlowPolicy::sample_chunk` (oldest first).
    pub fn frames_needed(&self) -> usize {
        self.n_obs.max(1)
    }

    /// Width of the flattened action chunk.
    pub fn chunk_dim(&self) -> usize {
        self.horizon * self.action_dim
    }
}

/// The policy's network, of either architecture.
pub enum PolicyNet {
    Mlp(FlowNet),
    Transformer(Box<FlowTransformer>),
}

impl PolicyNet {
    /// Declares the network `cfg.arch` names in `p`.
    pub fn new(cfg: &FlowNetConfig, p: &mut Params) -> Self {
        match &cfg.arch {
            Arch::Mlp => Self::Mlp(FlowNet::new(cfg, p)),
            Arch::Transformer(t) => Self::Transformer(Box::new(FlowTransformer::new(cfg, t, p))),
        }
    }

    /// The network's output: the clean action chunk (the flow's velocity is (x_t - chunk) / t).
    pub fn forward<O: Ops>(&self, o: &mut O, i: &FlowInputs<O::V>) -> Result<O::V> {
        match self {
            Self::Mlp(net) => net.forward(o, i),
            Self::Transformer(net) => net.forward(o, i, i.rows),
        }
    }

    /// The MLP, when it is one.
    pub fn mlp(&self) -> Option<&FlowNet> {
        match self {
            Self::Mlp(net) => Some(net),
            Self::Transformer(_) => None,
        }
    }
}

/// The network's layers (their weights live in a [`Params`]).
pub struct FlowNet {
    layers: FlowLayers,
    time: SinCos,
}

/// The dense layers of [`FlowNet`].
#[derive(Clone, Debug)]
pub struct FlowLayers {
    /// The context encoder: [obs, t, z] -> e.
    pub ctx1: Linear,
    pub ctx2: Linear,
    /// e -> every block's (gamma, beta).
    pub film: Linear,
    /// [x_t, obs, t, z] -> the first hidden layer.
    pub input: Linear,
    pub blocks: Vec<Linear>,
    pub out: Linear,
}

/// The network's inputs for a batch of `rows` rows: x (rows, chunk), t (rows, 1), obs (rows,
/// `obs_width`) and z (rows, `cond_dim`; None when unconditioned).
pub struct FlowInputs<V> {
    pub rows: usize,
    pub x: V,
    pub t: V,
    pub obs: V,
    pub z: Option<V>,
}

impl FlowNet {
    /// Declares the layers in `p` (names ctx1, ctx2, film, input, block0.., out).
    pub fn new(cfg: &FlowNetConfig, p: &mut Params) -> Self {
        let ctx_in = cfg.obs_width() + cfg.time_dim + cfg.cond_dim;
        let layers = FlowLayers {
            ctx1: Linear::new(p, "ctx1", ctx_in, cfg.ctx_width),
            ctx2: Linear::new(p, "ctx2", cfg.ctx_width, cfg.ctx_width),
            film: Linear::new(p, "film", cfg.ctx_width, 2 * cfg.width * cfg.n_blocks),
            input: Linear::new(p, "input", cfg.chunk_dim() + ctx_in, cfg.width),
            blocks: (0..cfg.n_blocks).map(|k| Linear::new(p, &format!("block{k}"), cfg.width, cfg.width)).collect(),
            out: Linear::new(p, "out", cfg.width, cfg.chunk_dim()),
        };
        Self { layers, time: SinCos::new(cfg.time_dim) }
    }

    /// The dense layers (their weights' ids).
    pub fn layers(&self) -> &FlowLayers {
        &self.layers
    }

    /// Width of the trunk's hidden layers.
    pub fn width(&self) -> usize {
        self.layers.input.n_out
    }

    /// The network's output: the clean action chunk (the flow's velocity is (x_t - chunk) / t).
    pub fn forward<O: Ops>(&self, o: &mut O, i: &FlowInputs<O::V>) -> Result<O::V> {
        let l = &self.layers;
        let temb = o.apply(self.time.clone(), &[&i.t])?;
        let ctx_in = match &i.z {
            Some(z) => o.apply(Concat, &[&i.obs, &temb, z])?,
            None => o.apply(Concat, &[&i.obs, &temb])?,
        };
        let a = o.apply(l.ctx1, &[&ctx_in])?;
        let a = o.apply(Gelu, &[&a])?;
        let e = o.apply(l.ctx2, &[&a])?;
        let e = o.apply(Gelu, &[&e])?;
        let film = o.apply(l.film, &[&e])?;
        let in0 = o.apply(Concat, &[&i.x, &ctx_in])?;
        let h = o.apply(l.input, &[&in0])?;
        let mut h = o.apply(Gelu, &[&h])?;
        for (k, block) in l.blocks.iter().enumerate() {
            let u = o.apply(*block, &[&h])?;
            h = o.apply(FilmGelu { k }, &[&u, &film])?;
        }
        o.apply(l.out, &[&h])
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};

    use super::{Arch, FlowInputs, FlowNetConfig, PolicyNet};
    use crate::nn::check::{NET_TOL, close, draw, flat, grads_match, random_params};
    use crate::nn::{CandleOps, CandleParams, Params, Tape};
    use crate::policy::TransformerConfig;
    use crate::rng::Rng;

    /// The policy networks over random small configurations (the MLP with and without
    /// conditioning, the transformer with one and two layers): output and every
    /// gradient equal candle's.
    #[test]
    fn the_flow_policy_matches_candle_autograd() {
        let mut rng = Rng::new(77);
        for case in 0..9 {
            let cfg = FlowNetConfig {
                obs_dim: 2 + rng.below(4),
                n_obs: 1 + rng.below(2),
                action_dim: 1 + rng.below(3),
                horizon: 1 + rng.below(3),
                cond_dim: [0, 1, 3][rng.below(3)],
                width: 4 + rng.below(6),
                ctx_width: 3 + rng.below(5),
                n_blocks: 1 + rng.below(3),
                time_dim: 2 * (1 + rng.below(3)),
                extra_obs: 0,
                clock: false,
                grip_timer: false,
                arch: if case >= 6 {
                    Arch::Transformer(TransformerConfig { d_model: 8, heads: 2, d_ff: 12, layers: 1 + case % 2 })
                } else {
                    Arch::Mlp
                },
            };
            let mut p = Params::new();
            let net = PolicyNet::new(&cfg, &mut p);
            random_params(&mut p, &mut rng);
            let rows = 1 + rng.below(8);
            let ow = cfg.obs_width();
            // The cases were drawn with a dropout mask per trunk layer (dropout is gone); those
            // draws stay, so the cases stay the ones this test has always run.
            for _ in 0..(cfg.n_blocks + 1) * rows * cfg.width {
                rng.unit();
            }
            let x = draw(&mut rng, rows * cfg.chunk_dim());
            let t: Vec<f32> = (0..rows).map(|_| rng.unit() as f32).collect();
            let obs = draw(&mut rng, rows * ow);
            let z = draw(&mut rng, rows * cfg.cond_dim);
            let r = draw(&mut rng, rows * cfg.chunk_dim());
            // The tape.
            let mut tape = Tape::new(&p, true);
            let inputs = FlowInputs {
                rows,
                x: tape.input(x.clone(), cfg.chunk_dim()),
                t: tape.input(t.clone(), 1),
                obs: tape.input(obs.clone(), ow),
                z: (cfg.cond_dim > 0).then(|| tape.input(z.clone(), cfg.cond_dim)),
            };
            let out = net.forward(&mut tape, &inputs).expect("tape");
            let y = tape.value(out).data.clone();
            let grads = tape.backward(out, r.clone());
            // candle.
            let cp = CandleParams::new(&p).expect("tensors");
            let tt = |v: &[f32], w: usize| Tensor::from_slice(v, (rows, w), &Device::Cpu).expect("tensor");
            let inputs = FlowInputs {
                rows,
                x: tt(&x, cfg.chunk_dim()),
                t: tt(&t, 1),
                obs: tt(&obs, ow),
                z: (cfg.cond_dim > 0).then(|| tt(&z, cfg.cond_dim)),
            };
            let yc = net.forward(&mut CandleOps { params: &cp }, &inputs).expect("candle");
            close(&y, &flat(&yc), NET_TOL, &format!("policy {case}: output"));
            let loss = (yc * tt(&r, cfg.chunk_dim())).and_then(|p| p.sum_all()).expect("loss");
            let store = loss.backward().expect("backward");
            grads_match(&p, &cp, &grads, &store, NET_TOL, &format!("policy {case}"));
        }
    }
}

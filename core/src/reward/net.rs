//! g(o_1..i, l): a small causal transformer over the strided observation history, conditioned on
//! the axis, with a linear head read at every step. r(tau | l) = sum_i g_i (paper Eq. 3), where
//! g_i is the step's increase of the head's value phi_i (see [`per_step`]). The paper's form,
//! g_i = phi_i itself, was measured and dropped (docs/notebook.md).
//!
//! Conditioning (one interface, two modes): in text mode the axis text's MiniLM embedding is
//! projected to a token added to every step's input (and, with [`NetConfig::axis_token`],
//! prepended to the sequence, where every step can attend to it), and mapped to the read-out
//! head's weights (so nearby phrasings read out alike); in heads mode the token is a learned
//! embedding per policy axis and the read-out head is per axis too (the paper's simulation
//! setting).
//!
//! Declared once on the layers of `crate::nn`: training (`step.rs`), scoring (`model.rs`) and the
//! candle forward pass (the gradient test) all run [`RewardNet::forward`]. A batch is packed: each
//! item's rows (its axis token if any, then one row per observation token) follow the previous item's,
//! without padding; a step sees only its past, so nothing else would change its values.

use serde::{Deserialize, Serialize};

use crate::Result;
use crate::nn::{Add, Attention, AttnMask, Columns, Dot, Embedding, LayerNorm, Linear, Ops, Params, Relu, Rows};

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
    /// The position code added to every token (models saved before this field read as
    /// [`Position::Sinusoid`]).
    #[serde(default)]
    pub position: Position,
    /// Whether the axis is also a token at the head of the sequence, which every step attends to
    /// (models saved before this field have one). Without it the axis reaches each step only
    /// through its input: a step's attention then averages its own history, and a still start
    /// gets a flat phi instead of one that drifts as the prefix outgrows the token.
    #[serde(default = "yes")]
    pub axis_token: bool,
}

fn yes() -> bool {
    true
}

/// The position code added to the embedded tokens: the transformer's sinusoids, (sin, cos) of
/// pos * 10000^(-2i/d) / k, with k 1, 16 or 64 (the fastest channel's period 2 pi k tokens).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Position {
    /// k = 1 (fastest period about 6 tokens), the code of models saved before the others
    /// existed: its fast channels put the same ripple into every episode's per-step reward g, in
    /// phase, whatever happens (up to 79% of an axis's power on Bimodal Square, RESULTS.md). No
    /// settings file trains with it; saved models that have it score as they were trained.
    #[default]
    Sinusoid,
    /// k = 16: the fastest period is about 100 tokens (400 steps at stride 4), so no channel
    /// oscillates within an event, and position stays readable along a Bimodal Square episode
    /// (its speed axis ranks held-out pairs as with k = 1).
    Slow16,
    /// k = 64: the fastest period is about 400 tokens, longer than any episode; an episode whose
    /// observations do not change gets a flat g.
    Slow,
}

impl Position {
    /// How many times slower than the transformer's usual code.
    pub fn slowdown(self) -> f64 {
        match self {
            Self::Sinusoid => 1.0,
            Self::Slow16 => 16.0,
            Self::Slow => 64.0,
        }
    }
}

/// What selects the axis of each item of a batch.
pub enum AxisIn<V> {
    /// (items, text_dim) unit-norm text embeddings.
    Text(V),
    /// The policy-axis index of each item (each below `n_axes`).
    Heads(Vec<usize>),
}

/// A packed batch, as the network reads it.
pub struct RewardInputs<V> {
    /// Observation tokens per item.
    pub lens: Vec<usize>,
    /// Every item's tokens, one after another: (sum of lens, obs_dim).
    pub obs: V,
    /// The sinusoidal position of every token in its item: (sum of lens, d_model).
    pub pos: V,
    pub axis: AxisIn<V>,
    /// The (item, token) pairs whose head value phi is wanted.
    pub read: Vec<(usize, usize)>,
}

struct Block {
    ln1: LayerNorm,
    qkv: Linear,
    proj: Linear,
    ln2: LayerNorm,
    ff1: Linear,
    ff2: Linear,
}

impl Block {
    fn new(cfg: &NetConfig, p: &mut Params, name: &str) -> Self {
        let d = cfg.d_model;
        let n = |part: &str| format!("{name}.{part}");
        Self {
            ln1: LayerNorm::new(p, &n("ln1"), d),
            qkv: Linear::new(p, &n("qkv"), d, 3 * d),
            proj: Linear::new(p, &n("proj"), d, d),
            ln2: LayerNorm::new(p, &n("ln2"), d),
            ff1: Linear::new(p, &n("ff1"), d, cfg.d_ff),
            ff2: Linear::new(p, &n("ff2"), cfg.d_ff, d),
        }
    }

    /// Pre-norm self-attention (mask `mask`, sequences `lens`) and a ReLU feed-forward block.
    fn forward<O: Ops>(&self, o: &mut O, h: &O::V, lens: &[usize], heads: usize, mask: AttnMask) -> Result<O::V> {
        let d = self.proj.n_out;
        let a = o.apply(self.ln1, &[h])?;
        let qkv = o.apply(self.qkv, &[&a])?;
        let q = o.apply(Columns { start: 0, len: d }, &[&qkv])?;
        let k = o.apply(Columns { start: d, len: d }, &[&qkv])?;
        let v = o.apply(Columns { start: 2 * d, len: d }, &[&qkv])?;
        let y = o.apply(Attention::packed(heads, lens.to_vec(), mask), &[&q, &k, &v])?;
        let y = o.apply(self.proj, &[&y])?;
        let h = o.apply(Add, &[h, &y])?;
        let a = o.apply(self.ln2, &[&h])?;
        let f = o.apply(self.ff1, &[&a])?;
        let f = o.apply(Relu, &[&f])?;
        let f = o.apply(self.ff2, &[&f])?;
        o.apply(Add, &[&h, &f])
    }
}

/// The conditioning layers of each mode.
enum Axis {
    /// The axis token from the text embedding, and the read-out weights and bias from it too.
    Text { text_in: Linear, text_head: Linear },
    /// A learned token, read-out weights and bias per policy axis.
    Heads { axis_tok: Embedding, head_w: Embedding, head_b: Embedding },
}

/// The per-step reward network (weights in a [`Params`]).
pub struct RewardNet {
    cfg: NetConfig,
    obs_in: Linear,
    axis: Axis,
    blocks: Vec<Block>,
    ln_f: LayerNorm,
}

impl RewardNet {
    /// Declares the layers in `p` (the names of the files earlier versions saved).
    pub fn new(cfg: &NetConfig, p: &mut Params) -> Self {
        let d = cfg.d_model;
        let axis = match cfg.conditioning {
            Conditioning::Text => Axis::Text {
                text_in: Linear::new(p, "text_in", cfg.text_dim, d),
                text_head: Linear::new(p, "text_head", cfg.text_dim, d + 1),
            },
            Conditioning::Heads => Axis::Heads {
                axis_tok: Embedding::new(p, "axis_tok", cfg.n_axes, d),
                head_w: Embedding::new(p, "head_w", cfg.n_axes, d),
                head_b: Embedding::new(p, "head_b", cfg.n_axes, 1),
            },
        };
        Self {
            cfg: cfg.clone(),
            obs_in: Linear::new(p, "obs_in", cfg.obs_dim, d),
            axis,
            blocks: (0..cfg.n_layers).map(|i| Block::new(cfg, p, &format!("block{i}"))).collect(),
            ln_f: LayerNorm::new(p, "ln_f", d),
        }
    }

    pub fn config(&self) -> &NetConfig {
        &self.cfg
    }

    /// The head's value phi (rows of `i.read`, 1 column) for a packed batch.
    pub fn forward<O: Ops>(&self, o: &mut O, i: &RewardInputs<O::V>) -> Result<O::V> {
        let n = i.lens.len();
        let item_of_step: Vec<usize> =
            i.lens.iter().enumerate().flat_map(|(u, &l)| std::iter::repeat_n(u, l)).collect();
        let tok = match (&self.axis, &i.axis) {
            (Axis::Text { text_in, .. }, AxisIn::Text(e)) => o.apply(*text_in, &[e])?,
            (Axis::Heads { axis_tok, .. }, AxisIn::Heads(idx)) => o.apply(axis_tok.at(idx.clone()), &[])?,
            _ => return Err(mode_mismatch()),
        }; // (items, d)
        // Each step's input: its token's projection, its position and the axis token.
        let x = o.apply(self.obs_in, &[&i.obs])?;
        let x = o.apply(Add, &[&x, &i.pos])?;
        let c = o.apply(Rows::of(item_of_step), &[&tok])?;
        let x = o.apply(Add, &[&x, &c])?;
        // Every item's rows: its axis token (if the model has one), then its steps; `first[u]`
        // is the row of item u's first step.
        let lead = usize::from(self.cfg.axis_token);
        let mut from = Vec::with_capacity(n * lead + i.lens.iter().sum::<usize>());
        let mut first = Vec::with_capacity(n);
        let mut s0 = 0;
        for (u, &l) in i.lens.iter().enumerate() {
            if self.cfg.axis_token {
                from.push((0, u));
            }
            first.push(from.len());
            from.extend((s0..s0 + l).map(|s| (1, s)));
            s0 += l;
        }
        let mut h = o.apply(Rows { from }, &[&tok, &x])?;
        let lens: Vec<usize> = i.lens.iter().map(|l| l + lead).collect();
        let mask = if self.cfg.axis_token { AttnMask::Prefixed { window: self.cfg.window } } else { AttnMask::Causal };
        for b in &self.blocks {
            h = b.forward(o, &h, &lens, self.cfg.n_heads, mask)?;
        }
        // The read-out at the rows asked for (the final norm is per row).
        let z = o.apply(Rows::of(i.read.iter().map(|&(u, t)| first[u] + t)), &[&h])?;
        let z = o.apply(self.ln_f, &[&z])?;
        let items = i.read.iter().map(|&(u, _)| u);
        let (w, b) = match (&self.axis, &i.axis) {
            (Axis::Text { text_head, .. }, AxisIn::Text(e)) => {
                let d = self.cfg.d_model;
                let wb = o.apply(*text_head, &[e])?; // (items, d + 1): read-out weights and bias
                let w = o.apply(Columns { start: 0, len: d }, &[&wb])?;
                let b = o.apply(Columns { start: d, len: 1 }, &[&wb])?;
                (o.apply(Rows::of(items.clone()), &[&w])?, o.apply(Rows::of(items), &[&b])?)
            }
            (Axis::Heads { head_w, head_b, .. }, AxisIn::Heads(idx)) => {
                let axes: Vec<usize> = items.map(|u| idx[u]).collect();
                (o.apply(head_w.at(axes.clone()), &[])?, o.apply(head_b.at(axes), &[])?)
            }
            _ => return Err(mode_mismatch()),
        };
        let phi = o.apply(Dot, &[&z, &w])?;
        o.apply(Add, &[&phi, &b])
    }
}

fn mode_mismatch() -> crate::Error {
    crate::Error::Internal("axis input does not match the model's conditioning mode")
}

/// The per-step rewards of one item from its head values phi_1..phi_T: g_1 = 0 and
/// g_i = phi_i - phi_(i-1). The head reads a potential of the prefix o_1..i; with the reward its
/// increase, r = sum_i g_i = phi_T - phi_1: a prefix's reward cannot grow just by being longer
/// (the shortcut a plain per-step head learns whenever one kind of episode is longer), and credit
/// lands where the state changes.
pub fn per_step(phi: &[f32]) -> Vec<f32> {
    let mut g = Vec::with_capacity(phi.len());
    for (t, p) in phi.iter().enumerate() {
        g.push(if t == 0 { 0.0 } else { p - phi[t - 1] });
    }
    g
}

/// Positions 0..t of width d in `code`, row-major: (sin, cos) of pos * 10000^(-2i/d) / k, k
/// [`Position::slowdown`].
pub(super) fn position_values(code: Position, t: usize, d: usize) -> Vec<f32> {
    let slow = code.slowdown();
    let mut v = vec![0f32; t * d];
    for pos in 0..t {
        for i in 0..d / 2 {
            let freq = (-(2.0 * i as f64 / d as f64) * 10000f64.ln()).exp() / slow;
            let a = pos as f64 * freq;
            v[pos * d + 2 * i] = a.sin() as f32;
            v[pos * d + 2 * i + 1] = a.cos() as f32;
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};

    use super::{AxisIn, Conditioning, NetConfig, Position, RewardInputs, RewardNet, position_values};
    use crate::nn::check::{NET_TOL, close, draw, flat, grads_match, random_params};
    use crate::nn::{CandleOps, CandleParams, Params, Tape};
    use crate::rng::Rng;

    /// The reward network over random small configurations (both conditioning modes, with and
    /// without a window, with and without the axis token, one and two blocks, items of 1 to 7 tokens, read at random rows):
    /// output and every gradient equal candle's.
    #[test]
    fn the_reward_network_matches_candle_autograd() {
        let mut rng = Rng::new(31);
        for case in 0..8 {
            let heads = 1 + rng.below(2);
            let cfg = NetConfig {
                obs_dim: 2 + rng.below(4),
                // At least 4 wide: a layer norm over 2 values outputs +/-1 whatever its input,
                // and the gradients behind it are then only eps's, too small to compare.
                d_model: heads * 2 * (2 + rng.below(2)),
                n_layers: 1 + case % 2,
                n_heads: heads,
                d_ff: 3 + rng.below(6),
                conditioning: if case % 4 < 2 { Conditioning::Text } else { Conditioning::Heads },
                n_axes: 3,
                text_dim: 5,
                window: (case % 3 == 2).then(|| rng.below(3)),
                position: Position::Sinusoid,
                // Without the axis token (and no window) in a text and a heads case.
                axis_token: !matches!(case, 1 | 3),
            };
            let mut p = Params::new();
            let net = RewardNet::new(&cfg, &mut p);
            random_params(&mut p, &mut rng);
            let lens: Vec<usize> = (0..=rng.below(4)).map(|_| 1 + rng.below(7)).collect();
            let steps: usize = lens.iter().sum();
            let n = lens.len();
            let d = cfg.d_model;
            let obs = draw(&mut rng, steps * cfg.obs_dim);
            let table = position_values(Position::Sinusoid, 8, d);
            let pos: Vec<f32> = lens.iter().flat_map(|&l| table[..l * d].to_vec()).collect();
            let e = draw(&mut rng, n * cfg.text_dim);
            let idx: Vec<usize> = (0..n).map(|_| rng.below(cfg.n_axes)).collect();
            let read: Vec<(usize, usize)> = (0..2 * n)
                .map(|_| {
                    let u = rng.below(n);
                    (u, rng.below(lens[u]))
                })
                .collect();
            let r = draw(&mut rng, read.len());
            let mut tape = Tape::new(&p, true);
            let axis = match cfg.conditioning {
                Conditioning::Text => AxisIn::Text(tape.input(e.clone(), cfg.text_dim)),
                Conditioning::Heads => AxisIn::Heads(idx.clone()),
            };
            let inputs = RewardInputs {
                lens: lens.clone(),
                obs: tape.input(obs.clone(), cfg.obs_dim),
                pos: tape.input(pos.clone(), d),
                axis,
                read: read.clone(),
            };
            let out = net.forward(&mut tape, &inputs).expect("tape");
            let y = tape.value(out).data.clone();
            let grads = tape.backward(out, r.clone());
            let cp = CandleParams::new(&p).expect("tensors");
            let tt = |v: &[f32], w: usize| Tensor::from_slice(v, (v.len() / w, w), &Device::Cpu).expect("tensor");
            let axis = match cfg.conditioning {
                Conditioning::Text => AxisIn::Text(tt(&e, cfg.text_dim)),
                Conditioning::Heads => AxisIn::Heads(idx.clone()),
            };
            let inputs = RewardInputs { lens, obs: tt(&obs, cfg.obs_dim), pos: tt(&pos, d), axis, read };
            let yc = net.forward(&mut CandleOps { params: &cp }, &inputs).expect("candle");
            close(&y, &flat(&yc), NET_TOL, &format!("reward {case}: output"));
            let loss = (yc * tt(&r, 1)).and_then(|p| p.sum_all()).expect("loss");
            let store = loss.backward().expect("backward");
            grads_match(&p, &cp, &grads, &store, NET_TOL, &format!("reward {case}"));
        }
    }
}

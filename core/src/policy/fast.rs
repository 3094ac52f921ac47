//! The policy network's forward pass for one sample in plain Rust, for inference: the same
//! arithmetic as `net.rs` (a test compares the two), without candle's per-operation overhead,
//! which dominates at batch size 1 (10 Euler steps x about 30 operations per chunk).

use candle_nn::VarMap;

use super::net::FlowNetConfig;
use crate::{Error, Result};

struct Dense {
    /// (out, in), row-major, as candle stores a Linear's weight.
    w: Vec<f32>,
    b: Vec<f32>,
    n_in: usize,
}

impl Dense {
    fn apply(&self, x: &[f32], out: &mut Vec<f32>) {
        *out = crate::matmul::few_rows(&self.w, &self.b, x.get(..self.n_in).unwrap_or(x), 1);
    }
}

/// GELU, tanh form (candle's `gelu`).
fn gelu(x: f32) -> f32 {
    0.5 * x * (1.0 + (0.797_884_6 * (x + 0.044_715 * x * x * x)).tanh())
}

fn gelu_all(v: &mut [f32]) {
    for x in v {
        *x = gelu(*x);
    }
}

/// A copy of the network's weights laid out for single-sample inference.
pub struct FastNet {
    cfg: FlowNetConfig,
    ctx1: Dense,
    ctx2: Dense,
    film: Dense,
    input: Dense,
    blocks: Vec<Dense>,
    out: Dense,
    freqs: Vec<f32>,
}

impl FastNet {
    /// Copies the weights out of `varmap` (names as `net.rs` creates them).
    pub fn new(cfg: &FlowNetConfig, varmap: &VarMap) -> Result<Self> {
        let data = varmap.data().lock().map_err(|_| Error::Invalid("weights lock poisoned".into()))?;
        let get = |name: &str| -> Result<Vec<f32>> {
            let v = data.get(name).ok_or_else(|| Error::Invalid(format!("policy weights lack '{name}'")))?;
            Ok(v.as_tensor().flatten_all()?.to_vec1::<f32>()?)
        };
        let dense = |name: &str, n_in: usize| -> Result<Dense> {
            Ok(Dense { w: get(&format!("{name}.weight"))?, b: get(&format!("{name}.bias"))?, n_in })
        };
        let ctx_in = cfg.obs_width() + cfg.time_dim + cfg.cond_dim;
        let blocks = (0..cfg.n_blocks).map(|k| dense(&format!("block{k}"), cfg.width)).collect::<Result<Vec<_>>>()?;
        let half = cfg.time_dim / 2;
        let freqs = (0..half).map(|k| (1000f32.ln() * k as f32 / (half.max(2) - 1) as f32).exp()).collect();
        Ok(Self {
            cfg: cfg.clone(),
            ctx1: dense("ctx1", ctx_in)?,
            ctx2: dense("ctx2", cfg.ctx_width)?,
            film: dense("film", cfg.ctx_width)?,
            input: dense("input", cfg.chunk_dim() + ctx_in)?,
            blocks,
            out: dense("out", cfg.width)?,
            freqs,
        })
    }

    /// The network's output for one sample (x: chunk, obs: network input, z: conditioning).
    pub fn forward(&self, x: &[f32], t: f32, obs: &[f32], z: &[f32]) -> Vec<f32> {
        let mut ctx_in = Vec::with_capacity(obs.len() + self.freqs.len() * 2 + z.len());
        ctx_in.extend_from_slice(obs);
        ctx_in.extend(self.freqs.iter().map(|f| (t * f).sin()));
        ctx_in.extend(self.freqs.iter().map(|f| (t * f).cos()));
        if self.cfg.cond_dim > 0 {
            ctx_in.extend_from_slice(z);
        }
        let (mut a, mut b) = (Vec::new(), Vec::new());
        self.ctx1.apply(&ctx_in, &mut a);
        gelu_all(&mut a);
        self.ctx2.apply(&a, &mut b);
        gelu_all(&mut b);
        let mut film = Vec::new();
        self.film.apply(&b, &mut film);
        let mut input = Vec::with_capacity(x.len() + ctx_in.len());
        input.extend_from_slice(x);
        input.extend_from_slice(&ctx_in);
        let mut h = Vec::new();
        self.input.apply(&input, &mut h);
        gelu_all(&mut h);
        let w = self.cfg.width;
        let mut u = Vec::new();
        for (k, layer) in self.blocks.iter().enumerate() {
            layer.apply(&h, &mut u);
            let gamma = &film[2 * k * w..(2 * k + 1) * w];
            let beta = &film[(2 * k + 1) * w..(2 * k + 2) * w];
            for ((ui, g), be) in u.iter_mut().zip(gamma).zip(beta) {
                *ui = gelu(*ui * (g + 1.0) + be);
            }
            std::mem::swap(&mut h, &mut u);
        }
        let mut out = Vec::new();
        self.out.apply(&h, &mut out);
        out
    }
}

//! Advantage Conditioning (after pi0.6's RECAP; paper appendix "Baselines"): no preferences. A
//! value function is fitted to the undiscounted return of r = -1 per step, 0 at a success and
//! `R_FAIL` at the end of a failure; the policy is conditioned, step by step, on the advantage
//! A_t = V(s_t+1) - V(s_t), standardised over the data like FPL's scores.
//!
//! Return targets (as the reference): a success at step T_s gives V_t = -(T_s - t) up to T_s and
//! 0 after it; a failure of length T gives V_t = R_FAIL - (T - 1 - t). Targets are z-scored for
//! the fit. Bimodal Square's success is the right peg, so left-peg demos count as failures.

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Linear, Module, Optimizer, ParamsAdamW, VarBuilder, VarMap, linear};

use crate::data::{Episode, Project};
use crate::policy::{EpisodeCond, MAX_SIGMA, Recipe};
use crate::rng::Rng;
use crate::{Error, Result};

/// The return of a failed episode's last step.
pub const R_FAIL: f32 = -100.0;
/// The name of the policy's one conditioning axis.
pub const AXIS: &str = "advantage";

/// Value-function fit settings (the reference: MLP 256-256-256, Adam 1e-3, batch 512; here
/// batch 256 for 1000 steps, about 4 passes over 200 demos, to keep the experiment on 2 cores).
#[derive(Clone, Debug)]
pub struct ValueOptions {
    pub width: usize,
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
    pub seed: u64,
}

impl Default for ValueOptions {
    fn default() -> Self {
        Self { width: 256, steps: 1000, batch: 256, lr: 1e-3, seed: 0 }
    }
}

/// The return-to-go targets of every observation 0..=len of `e`.
pub fn return_targets(e: &Episode) -> Vec<f32> {
    let len = e.meta.len;
    (0..=len)
        .map(|t| match e.meta.first_success_step {
            Some(s) => -(s.saturating_sub(t) as f32),
            None => R_FAIL - len.saturating_sub(t + 1) as f32,
        })
        .collect()
}

struct ValueNet {
    layers: Vec<Linear>,
}

impl ValueNet {
    fn new(input: usize, width: usize, vb: &VarBuilder<'_>) -> Result<Self> {
        let sizes = [input, width, width, width, 1];
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| Ok(linear(w[0], w[1], vb.pp(format!("v{i}")))?))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { layers })
    }

    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h)?;
            if i + 1 < self.layers.len() {
                h = h.relu()?;
            }
        }
        Ok(h)
    }
}

/// Per-column mean and spread (at least 1e-3) of `rows` of `width` values.
fn standardiser(rows: &[f32], width: usize) -> (Vec<f32>, Vec<f32>) {
    let n = (rows.len() / width.max(1)).max(1) as f32;
    let mut mean = vec![0f32; width];
    for r in rows.chunks(width) {
        mean.iter_mut().zip(r).for_each(|(m, x)| *m += x / n);
    }
    let mut var = vec![0f32; width];
    for r in rows.chunks(width) {
        var.iter_mut().zip(r).zip(&mean).for_each(|((v, x), m)| *v += (x - m).powi(2) / n);
    }
    (mean, var.iter().map(|v| v.sqrt().max(1e-3)).collect())
}

/// The fitted value function's advantages.
pub struct AdvantageFit {
    /// Per episode, the standardised advantage of every step (len values), clipped to
    /// +/-[`MAX_SIGMA`].
    pub per_episode: Vec<Vec<f32>>,
    /// Share of the return targets' variance the value function explains (R^2).
    pub r2: f32,
}

/// Fits the value function to `episodes` and returns the advantages of every step.
pub fn advantages(episodes: &[Episode], opts: &ValueOptions) -> Result<AdvantageFit> {
    let first = episodes.first().ok_or_else(|| Error::Invalid("no episodes to fit a value function on".into()))?;
    let dim = first.meta.obs_dim;
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for e in episodes {
        if e.meta.obs_dim != dim {
            return Err(Error::Invalid(format!("episode {}: {}-D observations, not {dim}", e.meta.id, e.meta.obs_dim)));
        }
        for (t, v) in return_targets(e).into_iter().enumerate() {
            xs.extend_from_slice(e.obs(t));
            ys.push(v);
        }
    }
    let (xm, xsd) = standardiser(&xs, dim);
    for r in xs.chunks_mut(dim) {
        r.iter_mut().zip(&xm).zip(&xsd).for_each(|((x, m), s)| *x = (*x - m) / s);
    }
    let (ym, ysd) = standardiser(&ys, 1);
    let ys: Vec<f32> = ys.iter().map(|y| (y - ym[0]) / ysd[0]).collect();

    let dev = Device::Cpu;
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let net = ValueNet::new(dim, opts.width, &vb)?;
    crate::nnutil::seeded_init(&varmap, opts.seed, 0x7A1E_0000, &dev)?;
    let params = ParamsAdamW { lr: opts.lr, weight_decay: 0.0, ..ParamsAdamW::default() };
    let mut opt = AdamW::new(varmap.all_vars(), params)?;
    let mut rng = Rng::derive(opts.seed, 0x7A1E_0001);
    let n = ys.len();
    let b = opts.batch.clamp(1, n.max(1));
    for _ in 0..opts.steps {
        let (mut bx, mut by) = (Vec::with_capacity(b * dim), Vec::with_capacity(b));
        for _ in 0..b {
            let i = rng.below(n);
            bx.extend_from_slice(&xs[i * dim..(i + 1) * dim]);
            by.push(ys[i]);
        }
        let pred = net.forward(&Tensor::from_vec(bx, (b, dim), &dev)?)?;
        let loss = (pred - Tensor::from_vec(by, (b, 1), &dev)?)?.sqr()?.mean_all()?;
        let lv = loss.to_scalar::<f32>()?;
        if !lv.is_finite() {
            return Err(Error::Invalid(format!("the value function's loss became {lv}")));
        }
        opt.backward_step(&loss)?;
    }
    let v: Vec<f32> = net.forward(&Tensor::from_vec(xs, (n, dim), &dev)?)?.flatten_all()?.to_vec1()?;
    let sse: f32 = v.iter().zip(&ys).map(|(p, y)| (p - y).powi(2)).sum();
    let r2 = 1.0 - sse / n.max(1) as f32; // the targets have unit variance

    let mut raw = Vec::with_capacity(episodes.len());
    let mut at = 0;
    for e in episodes {
        let vals = &v[at..=at + e.meta.len];
        raw.push(vals.windows(2).map(|w| w[1] - w[0]).collect::<Vec<f32>>());
        at += e.meta.len + 1;
    }
    let all: Vec<f32> = raw.iter().flatten().copied().collect();
    let (am, asd) = standardiser(&all, 1);
    let per_episode = raw
        .into_iter()
        .map(|a| a.into_iter().map(|x| ((x - am[0]) / asd[0]).clamp(-MAX_SIGMA, MAX_SIGMA)).collect())
        .collect();
    Ok(AdvantageFit { per_episode, r2 })
}

/// Every episode of the project, conditioned per step on its standardised advantage.
pub fn recipe(project: &Project, opts: &ValueOptions) -> Result<Recipe> {
    let episodes: Vec<Episode> = crate::methods::load_all(project)?.into_iter().filter(|e| e.meta.len > 0).collect();
    let adv = advantages(&episodes, opts)?;
    let cond = adv
        .per_episode
        .into_iter()
        .map(|a| EpisodeCond { per_step: a.into_iter().map(|x| vec![x]).collect(), weight: 1.0 })
        .collect();
    Ok(Recipe { method: "advantage-conditioning".into(), episodes, cond, axes: vec![AXIS.into()], reward_model: None })
}

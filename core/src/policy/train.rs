//! Flow-matching training as in pi0: t = 0.999 * Beta(1.5, 1) + 0.001, x_t = t * noise +
//! (1 - t) * a, target velocity noise - a, (weighted) MSE; AdamW with warm-up and cosine decay;
//! an exponential moving average of the weights (decay 1 - (1 + step)^-0.75, at most 0.9999) is
//! what gets saved.

use std::collections::BTreeMap;

use candle_core::Tensor;
use candle_nn::{AdamW, Optimizer, ParamsAdamW};

use super::data::PolicyData;
use super::model::FlowPolicy;
use super::net::Prediction;
use crate::rng::Rng;
use crate::{Error, Result};

/// Optimiser settings.
#[derive(Clone, Debug)]
pub struct PolicyTrainSettings {
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
    pub weight_decay: f64,
    pub warmup: usize,
    pub seed: u64,
    /// Half-width of the uniform noise added to every conditioning value (paper: 0.2).
    pub cond_noise: f32,
    /// Standard deviation (m) of the hand-position perturbation of each training sample: the
    /// hand in the input frames (and the object positions relative to it) is moved by the same
    /// offset, and the chunk's targets stay where the demo went, so the policy learns to steer
    /// back onto the demonstrated path from where its own imprecision leaves it (0: off).
    pub hand_noise_m: f32,
}

impl Default for PolicyTrainSettings {
    fn default() -> Self {
        Self {
            steps: 12_000,
            batch: 256,
            lr: 1e-3,
            weight_decay: 1e-3,
            warmup: 200,
            seed: 0,
            cond_noise: 0.2,
            hand_noise_m: 0.007,
        }
    }
}

/// What a progress callback sees.
#[derive(Clone, Copy, Debug)]
pub struct StepReport {
    pub step: usize,
    pub steps: usize,
    /// Mean loss over the last reporting interval.
    pub loss: f32,
}

/// How training ended.
#[derive(Clone, Debug)]
pub struct PolicyTrainOutcome {
    /// (step, mean loss) every `REPORT_EVERY` steps.
    pub losses: Vec<(usize, f32)>,
    /// Set when training stopped early on a non-finite loss (the EMA weights so far are kept).
    pub stopped: Option<String>,
}

/// Steps between progress reports.
pub const REPORT_EVERY: usize = 50;

/// t = 0.999 * Beta(1.5, 1) + 0.001; Beta(a, 1) is U^(1/a).
pub fn sample_time(rng: &mut Rng) -> f32 {
    (0.999 * rng.unit().powf(1.0 / 1.5) + 0.001) as f32
}

/// Trains `policy` on `data`; on return the policy holds the EMA weights.
pub fn train(
    policy: &FlowPolicy,
    data: &PolicyData,
    s: &PolicyTrainSettings,
    progress: &mut dyn FnMut(&StepReport) -> bool,
) -> Result<PolicyTrainOutcome> {
    if data.n == 0 {
        return Err(Error::Invalid("no training samples".into()));
    }
    let dev = policy.device().clone();
    let params = ParamsAdamW { lr: s.lr, beta1: 0.9, beta2: 0.95, eps: 1e-8, weight_decay: s.weight_decay };
    let mut opt = AdamW::new(policy.varmap.all_vars(), params)?;
    let mut ema: BTreeMap<String, Tensor> = crate::nnutil::snapshot(&policy.varmap)?;
    let mut rng = Rng::derive(s.seed, 0xF10F_7A1E);
    let (b, ow, cw, kd) = (s.batch.max(1), data.obs_width, data.chunk_width, data.cond_dim);
    let mut losses = Vec::new();
    let (mut acc, mut acc_n) = (0f64, 0usize);
    let mut stopped = None;
    for step in 0..s.steps {
        let lr = if step < s.warmup {
            s.lr * (step + 1) as f64 / s.warmup as f64
        } else {
            let p = (step - s.warmup) as f64 / (s.steps - s.warmup).max(1) as f64;
            s.lr * 0.5 * (1.0 + (std::f64::consts::PI * p).cos()).max(0.02)
        };
        opt.set_learning_rate(lr);
        let (mut obs, mut xt, mut target, mut ts, mut z, mut w) = (
            Vec::with_capacity(b * ow),
            Vec::with_capacity(b * cw),
            Vec::with_capacity(b * cw),
            Vec::with_capacity(b),
            Vec::with_capacity(b * kd),
            Vec::with_capacity(b),
        );
        for _ in 0..b {
            let i = rng.below(data.n);
            let mut o = data.obs[i * ow..(i + 1) * ow].to_vec();
            let mut chunk = data.chunks[i * cw..(i + 1) * cw].to_vec();
            if s.hand_noise_m > 0.0 {
                let delta: [f32; 3] = std::array::from_fn(|_| s.hand_noise_m * rng.normal() as f32);
                perturb_hand(
                    &data.norm,
                    &mut o[..data.frames_width],
                    &mut chunk,
                    policy.config.net.action_dim,
                    delta,
                    data.held[i],
                );
            }
            obs.extend_from_slice(&o);
            let t = sample_time(&mut rng);
            ts.push(t);
            for a in chunk {
                let e = rng.normal() as f32;
                xt.push(t * e + (1.0 - t) * a);
                match policy.config.net.predict {
                    Prediction::Velocity => target.push(e - a),
                    Prediction::Action => target.push(a),
                }
            }
            for &c in &data.cond[i * kd..(i + 1) * kd] {
                z.push(c + s.cond_noise * (2.0 * rng.unit() as f32 - 1.0));
            }
            w.push(data.weights[i]);
        }
        let obs = Tensor::from_vec(obs, (b, ow), &dev)?;
        let xt = Tensor::from_vec(xt, (b, cw), &dev)?;
        let target = Tensor::from_vec(target, (b, cw), &dev)?;
        let tt = Tensor::from_vec(ts, (b, 1), &dev)?;
        let zt = if kd > 0 { Some(Tensor::from_vec(z, (b, kd), &dev)?) } else { None };
        let wsum: f32 = w.iter().sum();
        let wt = Tensor::from_vec(w, b, &dev)?;
        let out = policy.output(&xt, &tt, &obs, zt.as_ref())?;
        // Velocity output: MSE to noise - a. Action output: MSE to a, which is the velocity
        // MSE weighted by t^2 (see `Prediction`).
        let per_sample = (out - target)?.sqr()?.mean(1)?;
        let loss = ((per_sample * wt)?.sum_all()? / f64::from(wsum.max(1e-12)))?;
        let lv = loss.to_scalar::<f32>()?;
        if !lv.is_finite() {
            stopped = Some(format!("loss became {lv} at step {step}; kept the weights averaged so far"));
            break;
        }
        opt.backward_step(&loss)?;
        let decay = (1.0 - (1.0 + step as f64).powf(-0.75)).min(0.9999);
        {
            let data = policy.varmap.data().lock().map_err(|_| Error::Invalid("weights lock poisoned".into()))?;
            for (k, var) in data.iter() {
                if let Some(e) = ema.get_mut(k) {
                    *e = ((&*e * decay)? + (var.as_tensor().detach() * (1.0 - decay))?)?.detach();
                }
            }
        }
        acc += f64::from(lv);
        acc_n += 1;
        if (step + 1) % REPORT_EVERY == 0 || step + 1 == s.steps {
            let mean = (acc / acc_n as f64) as f32;
            losses.push((step + 1, mean));
            (acc, acc_n) = (0.0, 0);
            if !progress(&StepReport { step: step + 1, steps: s.steps, loss: mean }) {
                stopped = Some(format!("cancelled at step {}", step + 1));
                break;
            }
        }
    }
    crate::nnutil::restore(&policy.varmap, &ema)?;
    policy.weights_changed();
    Ok(PolicyTrainOutcome { losses, stopped })
}

/// Moves the hand of one normalised sample by `delta` (m): the grip point of every frame by
/// +delta, and the chunk's targets (relative to the grip point) by -delta, so they still point
/// where the demo went. Objects lying free stay put (their positions relative to the grip point
/// move by -delta); the object held in the sample (`held`, an index into the task's objects)
/// moves with the hand (its world position and its anchor differences by +delta), so a carried
/// nut that is off course learns to be steered back onto the demo's path.
pub fn perturb_hand(
    norm: &super::data::Normalizer,
    obs: &mut [f32],
    chunk: &mut [f32],
    action_dim: usize,
    delta: [f32; 3],
    held: Option<u8>,
) {
    let dim = norm.obs_mean.len();
    let raw_dim = dim - 2 * norm.anchors.len();
    let held = held.map(usize::from);
    for frame in obs.chunks_exact_mut(dim) {
        for (d, dv) in delta.iter().enumerate() {
            let g = norm.grip_offset + d;
            frame[g] += dv / norm.obs_std[g];
            for (k, &r) in norm.relative_offsets.iter().enumerate() {
                if held != Some(k) {
                    frame[r + d] -= dv / norm.obs_std[r + d];
                }
            }
        }
        let Some(k) = held else { continue };
        let Some(&off) = norm.object_offsets.get(k) else { continue };
        for (d, dv) in delta.iter().enumerate() {
            frame[off + d] += dv / norm.obs_std[off + d];
        }
        for (i, a) in norm.anchors.iter().enumerate() {
            if a.offset == off {
                for (d, dv) in delta.iter().take(2).enumerate() {
                    let j = raw_dim + 2 * i + d;
                    frame[j] += dv / norm.obs_std[j];
                }
            }
        }
    }
    for (j, step) in chunk.chunks_exact_mut(action_dim.max(3)).enumerate() {
        for (d, dv) in delta.iter().enumerate() {
            step[d] -= dv / norm.act_std[j * action_dim + d];
        }
    }
}

//! Flow-matching training as in pi0: t = 0.999 * Beta(1.5, 1) + 0.001, x_t = t * noise +
//! (1 - t) * a, target velocity noise - a, (weighted) MSE; AdamW with warm-up and cosine decay;
//! an exponential moving average of the weights (decay 1 - (1 + step)^-0.75, at most 0.9999) is
//! what gets saved.

use super::batch::{Batch, Sampler};
use super::data::PolicyData;
use super::model::FlowPolicy;
use super::net::{FlowInputs, PolicyNet};
use super::snapshot::{self, Snapshot};
use crate::nn::{AdamSettings, AdamW, Grads, Params, Tape, parallel};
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
    /// Set when training was cancelled.
    pub stopped: Option<String>,
}

/// Steps between progress reports.
pub const REPORT_EVERY: usize = 50;

/// AdamW's constants for the policy (the learning rate follows the schedule).
fn adam_settings(weight_decay: f64) -> AdamSettings {
    AdamSettings { beta1: 0.9, beta2: 0.95, eps: 1e-8, weight_decay }
}

/// Trains `policy` on `data`; on return the policy holds the EMA weights.
///
/// Each step draws its batch's random words serially, cuts the batch into parts by its size
/// alone ([`parallel::parts`]), builds and runs each part on whichever thread is free, and adds
/// the parts' gradients in part order: the weights are the same bits on any number of threads.
pub fn train(
    policy: &FlowPolicy,
    data: &PolicyData,
    s: &PolicyTrainSettings,
    progress: &mut dyn FnMut(&StepReport) -> bool,
    snapshot: Option<(&Snapshot, &str)>,
) -> Result<PolicyTrainOutcome> {
    if data.n == 0 {
        return Err(Error::NothingToTrain("no training samples".into()));
    }
    let mut diverged = false;
    let initial = policy.params();
    let mut params = (*policy.params()).clone();
    let mut adam = AdamW::new(&params, adam_settings(s.weight_decay), true);
    let mut rng = Rng::derive(s.seed, 0xF10F_7A1E);
    let b = s.batch.max(1);
    let cfg = &policy.config.net;
    let sampler = Sampler { data, hand_noise_m: s.hand_noise_m, cond_noise: s.cond_noise, action_dim: cfg.action_dim };
    let mut losses = Vec::new();
    let (mut acc, mut acc_n) = (0f64, 0usize);
    let mut stopped = None;
    let ema_params = |params: &Params, adam: &AdamW| -> Result<Params> {
        let mut p = params.clone();
        p.set_values(adam.ema.as_deref().unwrap_or(params.values()))?;
        Ok(p)
    };
    let mut start = 0;
    if let Some((snap, key)) = snapshot
        && let Some(st) = snapshot::load(&snap.path, key)?
    {
        params.set_values(&st.params)?;
        adam.restore(st.m, st.v, st.t)?;
        adam.ema = st.ema;
        rng = Rng::from_state(st.rng);
        (losses, acc, acc_n, start) = (st.losses, st.acc, st.acc_n, st.step);
    }
    for step in start..s.steps {
        let lr = if step < s.warmup {
            s.lr * (step + 1) as f64 / s.warmup as f64
        } else {
            let p = (step - s.warmup) as f64 / (s.steps - s.warmup).max(1) as f64;
            s.lr * 0.5 * (1.0 + (std::f64::consts::PI * p).cos()).max(0.02)
        };
        let draw = sampler.draw(&mut rng, b);
        // MSE to the clean chunk a: the velocity MSE weighted by t^2 (the velocity is
        // (x_t - a) / t). Predicting the velocity itself was measured and dropped.
        let (lv, grads) = loss_and_grads(policy.net(), &params, b, draw.weight_sum(), &|lo, hi| draw.rows(lo, hi))?;
        if !lv.is_finite() {
            stopped = Some(format!("loss became {lv} at step {step}"));
            diverged = true;
            break;
        }
        let decay = (1.0 - (1.0 + step as f64).powf(-0.75)).min(0.9999);
        adam.step(&mut params, &grads, lr, decay as f32, (1.0 - decay) as f32);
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
        if let Some((snap, key)) = snapshot
            && snap.every > 0
            && (step + 1).is_multiple_of(snap.every)
            && step + 1 < s.steps
        {
            let (m, v, t) = adam.moments();
            let state = snapshot::RunState {
                step: step + 1,
                params: params.values().to_vec(),
                m: m.clone(),
                v: v.clone(),
                t,
                ema: adam.ema.clone(),
                rng: rng.state(),
                losses: losses.clone(),
                acc,
                acc_n,
            };
            snapshot::save(&snap.path, key, &state)?;
        }
    }
    policy.set_params(ema_params(&params, &adam)?);
    // Once the loss is non-finite the weights (and their average) have been moved by the steps
    // that led there: they are never handed on to be saved.
    if diverged || policy.params().values().iter().flatten().any(|v| !v.is_finite()) {
        policy.set_params((*initial).clone());
        return Err(crate::Error::Diverged(format!(
            "policy training diverged ({}); nothing was saved (try a lower --lr)",
            stopped.as_deref().unwrap_or("the weights became non-finite")
        )));
    }
    Ok(PolicyTrainOutcome { losses, stopped })
}

/// The weighted MSE of a batch of `rows` rows whose sample weights sum to `wsum`, and the
/// gradient of every weight. `part(lo, hi)` builds rows lo..hi; the parts
/// ([`parallel::parts`]) run on the current pool's threads and are added in order.
fn loss_and_grads(
    net: &PolicyNet,
    params: &Params,
    rows: usize,
    wsum: f32,
    part: &(dyn Fn(usize, usize) -> Batch + Sync),
) -> Result<(f32, Grads)> {
    let wsum = wsum.max(1e-12);
    let ranges = parallel::parts(rows);
    let results = parallel::map(&ranges, &|r| part_loss_and_grads(net, params, &part(r.start, r.end), wsum));
    let results = results.into_iter().collect::<Result<Vec<_>>>()?;
    let loss = results.iter().map(|(l, _)| l).sum();
    Ok((loss, parallel::sum_in_order(results.into_iter().map(|(_, g)| g).collect())))
}

/// The loss term and gradients that the rows of `b` add to a batch whose weights sum to `wsum`.
fn part_loss_and_grads(net: &PolicyNet, params: &Params, b: &Batch, wsum: f32) -> Result<(f32, Grads)> {
    let mut tape = Tape::new(params, true);
    let (out, cw) = forward_batch(net, &mut tape, b)?;
    let o = &tape.value(out).data;
    let mut loss = 0f32;
    let mut d_out = vec![0f32; o.len()];
    for r in 0..b.rows {
        let (o, tg) = (&o[r * cw..(r + 1) * cw], &b.target[r * cw..(r + 1) * cw]);
        let se: f32 = o.iter().zip(tg).map(|(a, t)| (a - t) * (a - t)).sum();
        loss += se / cw as f32 * b.w[r];
        let scale = 2.0 * b.w[r] / (cw as f32 * wsum);
        for ((d, a), t) in d_out[r * cw..(r + 1) * cw].iter_mut().zip(o).zip(tg) {
            *d = scale * (a - t);
        }
    }
    Ok((loss / wsum, tape.backward(out, d_out)))
}

/// The network's forward pass over batch `b` on `tape`: its output and the chunk width.
fn forward_batch(net: &PolicyNet, tape: &mut Tape<'_>, b: &Batch) -> Result<(crate::nn::Var, usize)> {
    let rows = b.rows.max(1);
    let (cw, ow, kd) = (b.xt.len() / rows, b.obs.len() / rows, b.z.len() / rows);
    let inputs = FlowInputs {
        rows: b.rows,
        x: tape.input(b.xt.clone(), cw),
        t: tape.input(b.t.clone(), 1),
        obs: tape.input(b.obs.clone(), ow),
        z: (kd > 0).then(|| tape.input(b.z.clone(), kd)),
    };
    Ok((net.forward(tape, &inputs)?, cw))
}

/// The training step's loss on one given batch (row-major obs, x_t, target, t, z, w as in
/// `train`), then the loss on the same batch after one AdamW step at `lr` (betas and eps as in
/// `train`): what a reference implementation must reproduce. Leaves the policy's weights as they were.
pub fn one_step_losses(
    policy: &FlowPolicy,
    batch: [&[f32]; 6],
    rows: usize,
    lr: f64,
    weight_decay: f64,
) -> Result<(f32, f32)> {
    let [obs, xt, target, t, z, w] = batch;
    let b = Batch {
        rows,
        obs: obs.to_vec(),
        xt: xt.to_vec(),
        target: target.to_vec(),
        t: t.to_vec(),
        z: z.to_vec(),
        w: w.to_vec(),
    };
    let wsum = b.w.iter().sum::<f32>();
    let mut params = (*policy.params()).clone();
    let (l0, grads) = loss_and_grads(policy.net(), &params, rows, wsum, &|lo, hi| b.rows(lo, hi))?;
    let mut adam = AdamW::new(&params, adam_settings(weight_decay), false);
    adam.step(&mut params, &grads, lr, 1.0, 0.0);
    let (l1, _) = loss_and_grads(policy.net(), &params, rows, wsum, &|lo, hi| b.rows(lo, hi))?;
    Ok((l0, l1))
}

#[cfg(test)]
mod tests;

//! Advantage Conditioning (after pi0.6's RECAP; paper appendix "Baselines"): no preferences. A
//! value function is fitted to the undiscounted return of r = -1 per step, 0 at a success and
//! `R_FAIL` at the end of a failure; the policy is conditioned, step by step, on the advantage
//! A_t = V(s_t+1) - V(s_t), standardised over the data like FPL's scores.
//!
//! Return targets (as the reference): a success at step T_s gives V_t = -(T_s - t) up to T_s and
//! 0 after it; a failure of length T gives V_t = R_FAIL - (T - 1 - t). Targets are z-scored for
//! the fit. Bimodal Square's success is the right peg, so left-peg demos count as failures.

use crate::data::{Episode, Project};
use crate::nn::{AdamSettings, AdamW, Grads, Linear, Ops, Params, Relu, Tape, parallel};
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

/// The value function: an MLP of ReLU layers (the reference's 256-256-256).
struct ValueNet {
    layers: Vec<Linear>,
}

impl ValueNet {
    fn new(input: usize, width: usize, p: &mut Params) -> Self {
        let sizes = [input, width, width, width, 1];
        Self {
            layers: sizes.windows(2).enumerate().map(|(i, w)| Linear::new(p, &format!("v{i}"), w[0], w[1])).collect(),
        }
    }

    /// V of every row of `x`.
    fn forward<O: Ops>(&self, o: &mut O, x: &O::V) -> Result<O::V> {
        let mut h = x.clone();
        for (i, l) in self.layers.iter().enumerate() {
            h = o.apply(*l, &[&h])?;
            if i + 1 < self.layers.len() {
                h = o.apply(Relu, &[&h])?;
            }
        }
        Ok(h)
    }

    /// The mean squared error of the rows `x` against `y` and its gradients, the batch cut into
    /// parts of [`parallel::PART_ROWS`] on the current threads and added in order.
    fn loss_and_grads(&self, p: &Params, x: &[f32], y: &[f32]) -> Result<(f32, Grads)> {
        let (n, dim) = (y.len(), x.len() / y.len().max(1));
        let parts = parallel::map(&parallel::parts(n), &|r| -> Result<(f32, Grads)> {
            let mut tape = Tape::new(p, true);
            let xv = tape.input(x[r.start * dim..r.end * dim].to_vec(), dim);
            let out = self.forward(&mut tape, &xv)?;
            let err: Vec<f32> = tape.value(out).data.iter().zip(&y[r.clone()]).map(|(a, b)| a - b).collect();
            let loss = err.iter().map(|e| e * e).sum::<f32>() / n as f32;
            let grads = tape.backward(out, err.iter().map(|e| 2.0 * e / n as f32).collect());
            Ok((loss, grads))
        });
        let parts = parts.into_iter().collect::<Result<Vec<_>>>()?;
        let loss = parts.iter().map(|(l, _)| l).sum();
        Ok((loss, parallel::sum_in_order(parts.into_iter().map(|(_, g)| g).collect())))
    }

    /// V of every row of `x` (forward passes of up to 4096 rows).
    fn values(&self, p: &Params, x: &[f32], dim: usize) -> Result<Vec<f32>> {
        let mut v = Vec::with_capacity(x.len() / dim.max(1));
        for chunk in x.chunks(4096 * dim.max(1)) {
            let mut tape = Tape::new(p, false);
            let xv = tape.input(chunk.to_vec(), dim);
            let out = self.forward(&mut tape, &xv)?;
            v.extend_from_slice(&tape.value(out).data);
        }
        Ok(v)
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
    let first =
        episodes.first().ok_or_else(|| Error::NothingToTrain("no episodes to fit a value function on".into()))?;
    let dim = first.meta.obs_dim;
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for e in episodes {
        if e.meta.obs_dim != dim {
            return Err(Error::episode(e.meta.id.clone(), format!("{}-D observations, not {dim}", e.meta.obs_dim)));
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

    let mut params = Params::new();
    let net = ValueNet::new(dim, opts.width, &mut params);
    params.init(opts.seed, 0x7A1E_0000);
    // candle's AdamW defaults, no weight decay.
    let settings = AdamSettings { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 };
    let mut opt = AdamW::new(&params, settings, false);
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
        let (lv, grads) = net.loss_and_grads(&params, &bx, &by)?;
        if !lv.is_finite() {
            return Err(Error::Diverged(format!("the value function's loss became {lv}")));
        }
        opt.step(&mut params, &grads, opts.lr, 1.0, 0.0);
    }
    let v = net.values(&params, &xs, dim)?;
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
    Ok(Recipe {
        method: super::Method::AdvantageConditioning,
        episodes,
        cond,
        axes: vec![AXIS.into()],
        reward_model: None,
    })
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};

    use super::ValueNet;
    use crate::nn::check::{NET_TOL, close, draw, flat, grads_match, random_params};
    use crate::nn::{CandleOps, CandleParams, Params, Tape};
    use crate::rng::Rng;

    /// The value network's output and every gradient equal candle's, for random small sizes; and
    /// the loss gradient of a batch of several parts is the same bits on 1 and 3 threads.
    #[test]
    fn the_value_network_matches_candle_autograd() {
        let mut rng = Rng::new(5);
        for case in 0..4 {
            let (dim, width, rows) = (1 + rng.below(5), 2 + rng.below(6), 1 + rng.below(9));
            let mut p = Params::new();
            let net = ValueNet::new(dim, width, &mut p);
            random_params(&mut p, &mut rng);
            let x = draw(&mut rng, rows * dim);
            let r = draw(&mut rng, rows);
            let mut tape = Tape::new(&p, true);
            let xv = tape.input(x.clone(), dim);
            let out = net.forward(&mut tape, &xv).unwrap();
            let y = tape.value(out).data.clone();
            let grads = tape.backward(out, r.clone());
            let cp = CandleParams::new(&p).unwrap();
            let xt = Tensor::from_slice(&x, (rows, dim), &Device::Cpu).unwrap();
            let yc = net.forward(&mut CandleOps { params: &cp }, &xt).unwrap();
            close(&y, &flat(&yc), NET_TOL, &format!("value {case}: output"));
            let loss = (yc * Tensor::from_slice(&r, (rows, 1), &Device::Cpu).unwrap()).unwrap().sum_all().unwrap();
            let store = loss.backward().unwrap();
            grads_match(&p, &cp, &grads, &store, NET_TOL, &format!("value {case}"));
        }
        let mut p = Params::new();
        let net = ValueNet::new(3, 8, &mut p);
        p.init(1, 2);
        let (x, y) = (draw(&mut rng, 300 * 3), draw(&mut rng, 300));
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| net.loss_and_grads(&p, &x, &y).unwrap())
        };
        let (one, three) = (run(1), run(3));
        assert_eq!(one.0.to_bits(), three.0.to_bits());
        assert_eq!(one.1, three.1);
    }
}

//! Flow-matching training as in pi0: t = 0.999 * Beta(1.5, 1) + 0.001, x_t = t * noise +
//! (1 - t) * a, target velocity noise - a, (weighted) MSE; AdamW with warm-up and cosine decay;
//! an exponential moving average of the weights (decay 1 - (1 + step)^-0.75, at most 0.9999) is
//! what gets saved.

use std::collections::BTreeMap;

use candle_core::{Device, Tensor};

use super::batch::{Batch, Sampler};
use super::data::PolicyData;
use super::elementwise::{self, FilmBack};
use super::model::FlowPolicy;
use crate::adamw::{AdamJob, AdamSettings};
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
    /// Dropout rate of the trunk's hidden units (the first layer and every FiLM block) during
    /// training; inverted scaling, so inference uses the network as it is (0: off).
    pub dropout: f32,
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
            dropout: 0.0,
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
    /// (step, score) of every checkpoint scored, and the step whose weights were kept.
    pub checkpoints: Vec<(usize, f64)>,
    pub kept_step: Option<usize>,
}

/// Checkpoint selection: at the steps `at` names, the EMA weights are put into the policy and
/// scored by `score` (rollouts in the simulator); training ends with the best-scoring weights
/// (ties: the later step) instead of the last.
pub struct Checkpoints<'a> {
    pub at: &'a dyn Fn(usize) -> bool,
    pub score: &'a mut dyn FnMut(&FlowPolicy) -> Result<f64>,
}

/// Steps between progress reports.
pub const REPORT_EVERY: usize = 50;

/// t = 0.999 * Beta(1.5, 1) + 0.001; Beta(a, 1) is U^(1/a).
pub fn sample_time(rng: &mut Rng) -> f32 {
    time_of(rng.unit())
}

/// [`sample_time`] from the uniform draw `u`.
pub(super) fn time_of(u: f64) -> f32 {
    (0.999 * u.powf(1.0 / 1.5) + 0.001) as f32
}

/// Trains `policy` on `data`; on return the policy holds the EMA weights (with `checkpoints`,
/// those of the best-scored checkpoint).
pub fn train(
    policy: &FlowPolicy,
    data: &PolicyData,
    s: &PolicyTrainSettings,
    progress: &mut dyn FnMut(&StepReport) -> bool,
    mut checkpoints: Option<Checkpoints<'_>>,
) -> Result<PolicyTrainOutcome> {
    if data.n == 0 {
        return Err(Error::Invalid("no training samples".into()));
    }
    if !(0.0..0.9).contains(&s.dropout) {
        return Err(Error::Invalid(format!("dropout {}: give a rate in [0, 0.9)", s.dropout)));
    }
    // The step runs on plain vectors (`FastTrainer`): the same forward pass, loss, gradients,
    // AdamW update and EMA as candle's autograd over `FlowNet` (a test compares them), without
    // candle's per-operation allocations and its composite GELU backward, which took about 80% of
    // a step; the matrix products call gemm directly (`crate::matmul`).
    let mut net = FastTrainer::new(policy)?;
    let adam = AdamSettings { beta1: 0.9, beta2: 0.95, eps: 1e-8, weight_decay: s.weight_decay };
    let mut ema: Vec<Vec<f32>> = net.params().iter().map(|p| p.to_vec()).collect();
    let mut rng = Rng::derive(s.seed, 0xF10F_7A1E);
    let b = s.batch.max(1);
    let cfg = &policy.config.net;
    let sampler = Sampler {
        data,
        s,
        action_dim: cfg.action_dim,
        predict: cfg.predict,
        drop_width: cfg.width * (cfg.n_blocks + 1),
    };
    let mut losses = Vec::new();
    let (mut acc, mut acc_n) = (0f64, 0usize);
    let mut stopped = None;
    let mut scored = Vec::new();
    let mut best: Option<(f64, usize, Vec<Vec<f32>>)> = None;
    for step in 0..s.steps {
        let lr = if step < s.warmup {
            s.lr * (step + 1) as f64 / s.warmup as f64
        } else {
            let p = (step - s.warmup) as f64 / (s.steps - s.warmup).max(1) as f64;
            s.lr * 0.5 * (1.0 + (std::f64::consts::PI * p).cos()).max(0.02)
        };
        let draw = sampler.draw(&mut rng, b);
        // Velocity output: MSE to noise - a. Action output: MSE to a, which is the velocity
        // MSE weighted by t^2 (see `Prediction`).
        let (lv, grads) = net.part_grads(b, draw.weight_sum(), &|lo, hi| draw.rows(lo, hi));
        if !lv.is_finite() {
            stopped = Some(format!("loss became {lv} at step {step}; kept the weights averaged so far"));
            break;
        }
        let decay = (1.0 - (1.0 + step as f64).powf(-0.75)).min(0.9999);
        net.adamw_ema_step(&grads, lr, &adam, Some((&mut ema, decay as f32, (1.0 - decay) as f32)));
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
        if let Some(c) = checkpoints.as_mut().filter(|c| (c.at)(step + 1)) {
            put_weights(policy, &net, &ema)?;
            let score = (c.score)(policy)?;
            scored.push((step + 1, score));
            if best.as_ref().is_none_or(|(b, _, _)| score >= *b) {
                best = Some((score, step + 1, ema.clone()));
            }
        }
    }
    let kept_step = match best {
        Some((_, step, weights)) if stopped.is_none() => {
            put_weights(policy, &net, &weights)?;
            Some(step)
        }
        _ => {
            put_weights(policy, &net, &ema)?;
            None
        }
    };
    Ok(PolicyTrainOutcome { losses, stopped, checkpoints: scored, kept_step })
}

/// Puts plain weight vectors (laid out as [`FastTrainer::params`]) into the policy.
fn put_weights(policy: &FlowPolicy, net: &FastTrainer, weights: &[Vec<f32>]) -> Result<()> {
    crate::nnutil::restore(&policy.varmap, &net.named(weights)?)?;
    policy.weights_changed();
    Ok(())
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
        drop: Vec::new(),
    };
    let mut net = FastTrainer::new(policy)?;
    let (l0, grads) = net.loss_and_grads(&b);
    net.adamw_step(grads, lr, &AdamSettings { beta1: 0.9, beta2: 0.95, eps: 1e-8, weight_decay });
    let (l1, _) = net.loss_and_grads(&b);
    Ok((l0, l1))
}

/// A linear layer's weights as plain vectors: `w` (n_out, n_in) row-major, as candle stores them.
struct Dense {
    name: String,
    w: Vec<f32>,
    b: Vec<f32>,
    n_in: usize,
    n_out: usize,
}

/// A layer's weight and bias gradients, and the gradient of its input when asked for.
type LayerGrads = (Vec<f32>, Vec<f32>, Option<Vec<f32>>);

/// What the forward pass keeps for the backward pass.
struct Cache {
    ctx_in: Vec<f32>,
    in0: Vec<f32>,
    /// Pre-activations and tanh of ctx1, ctx2, input and every block (in that order).
    pre: Vec<Vec<f32>>,
    tanh: Vec<Vec<f32>>,
    /// Activations after each GELU: ctx1, ctx2 (= e), input (= h0), blocks (h1..hN).
    act: Vec<Vec<f32>>,
    /// Each block's linear output before FiLM.
    u: Vec<Vec<f32>>,
    film: Vec<f32>,
    out: Vec<f32>,
}

/// The policy network's training step on plain vectors: forward pass, weighted MSE, hand-written
/// backward pass (matrix products through gemm, `crate::matmul`) and a fused AdamW update. The layer
/// order is `FlowNet`'s: ctx1, ctx2, film, input, block0.., out.
pub(crate) struct FastTrainer {
    cfg: super::net::FlowNetConfig,
    layers: Vec<Dense>,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
    step_t: i32,
    freqs: Vec<f32>,
}

const CTX1: usize = 0;
const CTX2: usize = 1;
const FILM: usize = 2;
const INPUT: usize = 3;
const BLOCK0: usize = 4;

impl FastTrainer {
    /// Copies the policy's current weights.
    pub fn new(policy: &FlowPolicy) -> Result<Self> {
        let cfg = policy.config.net.clone();
        let mut names = vec!["ctx1".to_owned(), "ctx2".into(), "film".into(), "input".into()];
        names.extend((0..cfg.n_blocks).map(|k| format!("block{k}")));
        names.push("out".into());
        let data = policy.varmap.data().lock().map_err(|_| Error::Invalid("weights lock poisoned".into()))?;
        let get = |key: String| -> Result<(Vec<f32>, Vec<usize>)> {
            let var = data.get(&key).ok_or_else(|| Error::Invalid(format!("policy weight {key} missing")))?;
            Ok((var.as_tensor().flatten_all()?.to_vec1::<f32>()?, var.dims().to_vec()))
        };
        let mut layers = Vec::with_capacity(names.len());
        for name in names {
            let (w, dims) = get(format!("{name}.weight"))?;
            let (b, _) = get(format!("{name}.bias"))?;
            let [n_out, n_in] = dims[..] else {
                return Err(Error::Invalid(format!("policy weight {name}.weight is not a matrix")));
            };
            layers.push(Dense { name, w, b, n_in, n_out });
        }
        drop(data);
        let m = layers.iter().flat_map(|l| [vec![0.0; l.w.len()], vec![0.0; l.b.len()]]).collect::<Vec<_>>();
        let v = m.clone();
        let half = cfg.time_dim / 2;
        let freqs = (0..half).map(|k| (1000f32.ln() * k as f32 / (half.max(2) - 1) as f32).exp()).collect::<Vec<f32>>();
        Ok(Self { cfg, layers, m, v, step_t: 0, freqs })
    }

    /// Every weight vector, in the order of [`Self::named`]: each layer's weight, then its bias.
    pub fn params(&self) -> Vec<&[f32]> {
        self.layers.iter().flat_map(|l| [l.w.as_slice(), l.b.as_slice()]).collect()
    }

    /// Vectors laid out as [`Self::params`] as candle tensors named as in the `VarMap`.
    pub fn named(&self, vals: &[Vec<f32>]) -> Result<BTreeMap<String, Tensor>> {
        let mut out = BTreeMap::new();
        for (l, wb) in self.layers.iter().zip(vals.chunks_exact(2)) {
            out.insert(format!("{}.weight", l.name), Tensor::from_slice(&wb[0], (l.n_out, l.n_in), &Device::Cpu)?);
            out.insert(format!("{}.bias", l.name), Tensor::from_slice(&wb[1], l.n_out, &Device::Cpu)?);
        }
        Ok(out)
    }

    /// x (rows, n_in) times W^T plus the bias.
    fn linear(&self, k: usize, x: &[f32], rows: usize) -> Vec<f32> {
        crate::matmul::linear(&self.layers[k].w, &self.layers[k].b, x, rows)
    }

    /// Gradients of layer `k` from dy (rows, n_out) and its input x: dW = dy^T x, db = column
    /// sums; dx = dy W when `need_dx`.
    fn linear_back(&self, k: usize, dy: &[f32], x: &[f32], rows: usize, need_dx: bool) -> LayerGrads {
        crate::matmul::linear_back(&self.layers[k].w, self.layers[k].n_out, dy, x, rows, need_dx)
    }

    fn forward(&self, b: &Batch) -> Cache {
        let (rows, cfg) = (b.rows, &self.cfg);
        let (ow, cw, kd) = (cfg.obs_width(), cfg.chunk_dim(), if cfg.cond_dim > 0 { cfg.cond_dim } else { 0 });
        let half = self.freqs.len();
        let ci = ow + 2 * half + kd;
        let mut ctx_in = Vec::with_capacity(rows * ci);
        let mut in0 = Vec::with_capacity(rows * (cw + ci));
        for r in 0..rows {
            let start = ctx_in.len();
            ctx_in.extend_from_slice(&b.obs[r * ow..(r + 1) * ow]);
            let t = b.t[r];
            ctx_in.extend(self.freqs.iter().map(|f| (t * f).sin()));
            ctx_in.extend(self.freqs.iter().map(|f| (t * f).cos()));
            ctx_in.extend_from_slice(&b.z[r * kd..(r + 1) * kd]);
            in0.extend_from_slice(&b.xt[r * cw..(r + 1) * cw]);
            in0.extend_from_slice(&ctx_in[start..]);
        }
        let mut pre = Vec::new();
        let mut tanh = Vec::new();
        let mut act = Vec::new();
        let gelu_layer = |y: Vec<f32>, pre: &mut Vec<Vec<f32>>, tanh: &mut Vec<Vec<f32>>| -> Vec<f32> {
            let (th, a) = elementwise::gelu(&y);
            pre.push(y);
            tanh.push(th);
            a
        };
        let y1 = self.linear(CTX1, &ctx_in, rows);
        act.push(gelu_layer(y1, &mut pre, &mut tanh));
        let y2 = self.linear(CTX2, &act[0], rows);
        act.push(gelu_layer(y2, &mut pre, &mut tanh));
        let film = self.linear(FILM, &act[1], rows);
        let w = cfg.width;
        let yi = self.linear(INPUT, &in0, rows);
        act.push(gelu_layer(yi, &mut pre, &mut tanh));
        b.drop_units(&mut act[2], 0, w);
        let fw = 2 * w * cfg.n_blocks;
        let mut u = Vec::with_capacity(cfg.n_blocks);
        for k in 0..cfg.n_blocks {
            let uk = self.linear(BLOCK0 + k, &act[2 + k], rows);
            let sk = elementwise::film(&uk, &film, k, w, fw);
            u.push(uk);
            act.push(gelu_layer(sk, &mut pre, &mut tanh));
            b.drop_units(&mut act[3 + k], k + 1, w);
        }
        let out = self.linear(BLOCK0 + cfg.n_blocks, &act[2 + cfg.n_blocks], rows);
        Cache { ctx_in, in0, pre, tanh, act, u, film, out }
    }

    /// The network's output for a batch (what `FlowNet::forward` computes).
    #[cfg(test)]
    pub fn output(&self, b: &Batch) -> Vec<f32> {
        self.forward(b).out
    }

    /// The weighted MSE of the batch and the gradient of every weight (laid out as [`Self::params`]).
    ///
    /// With more than one thread ([`crate::matmul::threads`]: RAYON_NUM_THREADS, else the cores;
    /// 1 inside a rayon task) and at least 32 rows, the two halves of the batch run on two threads
    /// and their gradients are added: at these sizes that scales better than splitting each matrix
    /// product (gemm's own threading), which made two threads slower than one. The two ways sum in
    /// different orders, so a seeded run on one thread and on two differ by rounding.
    pub fn loss_and_grads(&self, b: &Batch) -> (f32, Vec<Vec<f32>>) {
        let wsum = b.w.iter().sum::<f32>();
        let (loss, mut grads) = self.part_grads(b.rows, wsum, &|lo, hi| b.rows(lo, hi));
        let mut total = grads.swap_remove(0);
        for g in &grads {
            for (a, b) in total.iter_mut().zip(g) {
                crate::wide::add_into(a, b);
            }
        }
        (loss, total)
    }

    /// How many parts a batch of `rows` rows runs in: 2 with more than one thread
    /// ([`crate::matmul::threads`]: RAYON_NUM_THREADS, else the cores; 1 inside a rayon task)
    /// and at least 32 rows, else 1.
    pub fn parts(rows: usize) -> usize {
        if crate::matmul::threads() < 2 || rows < 32 { 1 } else { 2 }
    }

    /// The loss of a batch of `rows` rows whose sample weights sum to `wsum`, and each part's
    /// share of the gradients (their sum is the batch's; [`Self::adamw_ema_step`] adds them).
    /// `part(lo, hi)` builds rows lo..hi: with two parts ([`Self::parts`]) each thread builds
    /// its own half, the first `rows / 2` rows, then runs it.
    pub fn part_grads(
        &self,
        rows: usize,
        wsum: f32,
        part: &(dyn Fn(usize, usize) -> Batch + Sync),
    ) -> (f32, Vec<Vec<Vec<f32>>>) {
        let wsum = wsum.max(1e-12);
        if Self::parts(rows) < 2 {
            let (loss, g) = self.partial(&part(0, rows), wsum);
            return (loss, vec![g]);
        }
        let half = rows / 2;
        let ((l1, g1), (l2, g2)) =
            crate::matmul::join(|| self.partial(&part(0, half), wsum), || self.partial(&part(half, rows), wsum));
        (l1 + l2, vec![g1, g2])
    }

    /// [`Self::loss_and_grads`] of the rows of `b`, whose share of the batch's weight is
    /// `wsum` in total: the loss term and gradients these rows add to the whole batch's.
    fn partial(&self, b: &Batch, wsum: f32) -> (f32, Vec<Vec<f32>>) {
        let c = self.forward(b);
        let (rows, cfg) = (b.rows, &self.cfg);
        let cw = cfg.chunk_dim();
        let mut loss = 0f32;
        let mut d_out = vec![0f32; rows * cw];
        for r in 0..rows {
            let (o, tg) = (&c.out[r * cw..(r + 1) * cw], &b.target[r * cw..(r + 1) * cw]);
            let se: f32 = o.iter().zip(tg).map(|(a, t)| (a - t) * (a - t)).sum();
            loss += se / cw as f32 * b.w[r];
            let scale = 2.0 * b.w[r] / (cw as f32 * wsum);
            for ((d, a), t) in d_out[r * cw..(r + 1) * cw].iter_mut().zip(o).zip(tg) {
                *d = scale * (a - t);
            }
        }
        let loss = loss / wsum;
        let n = self.layers.len();
        let mut grads: Vec<Vec<f32>> = vec![Vec::new(); 2 * n];
        let mut put = |k: usize, dw: Vec<f32>, db: Vec<f32>| {
            grads[2 * k] = dw;
            grads[2 * k + 1] = db;
        };
        let nb = cfg.n_blocks;
        let w = cfg.width;
        let fw = 2 * w * nb;
        let (dw, db, dh) = self.linear_back(BLOCK0 + nb, &d_out, &c.act[2 + nb], rows, true);
        put(BLOCK0 + nb, dw, db);
        let mut dh = dh.unwrap_or_default();
        let mut dfilm = vec![0f32; rows * fw];
        for k in (0..nb).rev() {
            // h_(k+1) = drop(gelu(s_k)), s_k = u_k * (1 + gamma_k) + beta_k.
            b.drop_units(&mut dh, k + 1, w);
            let back = FilmBack { s: &c.pre[3 + k], th: &c.tanh[3 + k], dh: &dh, u: &c.u[k], film: &c.film };
            let du = elementwise::film_back(&back, &mut dfilm, k, w, fw);
            let (dw, db, dx) = self.linear_back(BLOCK0 + k, &du, &c.act[2 + k], rows, true);
            put(BLOCK0 + k, dw, db);
            dh = dx.unwrap_or_default();
        }
        // h0 = drop(gelu(input(in0))); in0 is data, so no gradient flows further.
        b.drop_units(&mut dh, 0, w);
        elementwise::gelu_back(&mut dh, &c.pre[2], &c.tanh[2]);
        let (dw, db, _) = self.linear_back(INPUT, &dh, &c.in0, rows, false);
        put(INPUT, dw, db);
        let (dw, db, de) = self.linear_back(FILM, &dfilm, &c.act[1], rows, true);
        put(FILM, dw, db);
        let mut de = de.unwrap_or_default();
        elementwise::gelu_back(&mut de, &c.pre[1], &c.tanh[1]);
        let (dw, db, dg1) = self.linear_back(CTX2, &de, &c.act[0], rows, true);
        put(CTX2, dw, db);
        let mut dg1 = dg1.unwrap_or_default();
        elementwise::gelu_back(&mut dg1, &c.pre[0], &c.tanh[0]);
        let (dw, db, _) = self.linear_back(CTX1, &dg1, &c.ctx_in, rows, false);
        put(CTX1, dw, db);
        (loss, grads)
    }

    /// One AdamW step with candle's arithmetic (`candle_nn::AdamW::step`): decoupled weight
    /// decay on every weight, bias-corrected moments.
    pub fn adamw_step(&mut self, grads: Vec<Vec<f32>>, lr: f64, a: &AdamSettings) {
        self.adamw_ema_step(&[grads], lr, a, None);
    }

    /// [`Self::adamw_step`] with the gradient given in parts (one or two, laid out as
    /// [`Self::params`], added as it is read), then, with `ema` = (averages laid out as
    /// [`Self::params`], keep, take), each average set to keep * average + take * new weight,
    /// in the same pass over memory. Two threads (when there are two) take half of the weights each.
    pub fn adamw_ema_step(
        &mut self,
        grads: &[Vec<Vec<f32>>],
        lr: f64,
        a: &AdamSettings,
        ema: Option<(&mut [Vec<f32>], f32, f32)>,
    ) {
        self.step_t += 1;
        let (ema, keep, take) = match ema {
            Some((e, keep, take)) => (Some(e), keep, take),
            None => (None, 1.0, 0.0),
        };
        let mut ema_iter = ema.map(|e| e.iter_mut());
        let mut jobs: Vec<AdamJob<'_>> = Vec::with_capacity(grads[0].len());
        let params = self.layers.iter_mut().flat_map(|l| [&mut l.w, &mut l.b]);
        for (k, ((p, m), v)) in params.zip(&mut self.m).zip(&mut self.v).enumerate() {
            let e = ema_iter.as_mut().and_then(Iterator::next).map(Vec::as_mut_slice);
            let g2 = grads.get(1).map(|g| g[k].as_slice());
            jobs.push(AdamJob { p, g: &grads[0][k], g2, m, v, e });
        }
        crate::adamw::step(&mut jobs, a, lr, self.step_t, keep, take);
    }
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};
    use candle_nn::{AdamW, Optimizer, ParamsAdamW};

    use super::{AdamSettings, BLOCK0, Batch, CTX1, Checkpoints, FILM, FastTrainer, INPUT, PolicyTrainSettings, train};
    use crate::data::TaskKind;
    use crate::policy::batch::dropout_mask;
    use crate::policy::{FlowNetConfig, FlowPolicy, Normalizer, PolicyConfig, PolicyData, Prediction};
    use crate::rng::Rng;

    fn small_policy(cond_dim: usize) -> FlowPolicy {
        let net = FlowNetConfig {
            obs_dim: 5,
            n_obs: 2,
            action_dim: 4,
            horizon: 3,
            cond_dim,
            width: 16,
            ctx_width: 8,
            n_blocks: 2,
            time_dim: 8,
            extra_obs: 0,
            clock: false,
            history: Vec::new(),
            grip_timer: false,
            predict: Prediction::Action,
        };
        let norm = Normalizer {
            obs_mean: vec![0.0; 5],
            obs_std: vec![1.0; 5],
            act_mean: vec![0.0; 12],
            act_std: vec![1.0; 12],
            grip_offset: 0,
            relative_offsets: Vec::new(),
            anchors: Vec::new(),
            object_offsets: Vec::new(),
            obs_range: Vec::new(),
        };
        let config = PolicyConfig {
            net,
            norm,
            n_exec: 2,
            task: TaskKind::BimodalSquare,
            method: "test".into(),
            axes: Vec::new(),
            reward_model: None,
        };
        let policy = FlowPolicy::new(config, 3).unwrap();
        // Non-zero biases, so their gradients and the FiLM path are exercised.
        let mut rng = Rng::new(9);
        for var in policy.varmap.all_vars() {
            let n = var.elem_count();
            let v: Vec<f32> = (0..n).map(|_| 0.3 * rng.normal() as f32).collect();
            var.set(&Tensor::from_vec(v, var.dims(), &Device::Cpu).unwrap()).unwrap();
        }
        policy
    }

    fn batch(rows: usize, kd: usize) -> Batch {
        let mut rng = Rng::new(5);
        let mut draw = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.normal() as f32).collect() };
        let w = (0..rows).map(|r| 0.5 + r as f32 * 0.25).collect();
        Batch {
            rows,
            obs: draw(rows * 10),
            xt: draw(rows * 12),
            target: draw(rows * 12),
            t: (0..rows).map(|r| 0.05 + 0.9 * r as f32 / rows as f32).collect(),
            z: draw(rows * kd),
            w,
            drop: Vec::new(),
        }
    }

    /// The loss of train.rs's candle formulation (kept as the reference).
    fn candle_loss(policy: &FlowPolicy, b: &Batch, kd: usize) -> Tensor {
        let dev = Device::Cpu;
        let xt = Tensor::from_slice(&b.xt, (b.rows, 12), &dev).unwrap();
        let tt = Tensor::from_slice(&b.t, (b.rows, 1), &dev).unwrap();
        let obs = Tensor::from_slice(&b.obs, (b.rows, 10), &dev).unwrap();
        let z = (kd > 0).then(|| Tensor::from_slice(&b.z, (b.rows, kd), &dev).unwrap());
        let target = Tensor::from_slice(&b.target, (b.rows, 12), &dev).unwrap();
        let wt = Tensor::from_slice(&b.w, b.rows, &dev).unwrap();
        let wsum: f32 = b.w.iter().sum();
        let out = policy.output(&xt, &tt, &obs, z.as_ref()).unwrap();
        let per_sample = (out - target).unwrap().sqr().unwrap().mean(1).unwrap();
        ((per_sample * wt).unwrap().sum_all().unwrap() / f64::from(wsum)).unwrap()
    }

    /// Every weight of `p`, in name order.
    fn weights(p: &FlowPolicy) -> Vec<f32> {
        let snap = crate::nnutil::snapshot(&p.varmap).unwrap();
        snap.values().flat_map(|t| t.flatten_all().unwrap().to_vec1::<f32>().unwrap()).collect()
    }

    /// Training with checkpoint selection ends with the weights of the checkpoint scored best
    /// (here the middle one of three), not the last; the scores and the kept step are reported.
    #[test]
    fn checkpoint_selection_keeps_the_best_scored_weights() {
        let policy = small_policy(0);
        let n = 40;
        let mut rng = Rng::new(11);
        let mut draw = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.normal() as f32).collect() };
        let data = PolicyData {
            obs: draw(n * 10),
            chunks: draw(n * 12),
            cond: Vec::new(),
            weights: vec![1.0; n],
            held: vec![None; n],
            norm: policy.config.norm.clone(),
            n,
            obs_width: 10,
            frames_width: 10,
            chunk_width: 12,
            cond_dim: 0,
        };
        let s = PolicyTrainSettings { steps: 30, batch: 8, warmup: 2, hand_noise_m: 0.0, ..Default::default() };
        let at = |step: usize| step.is_multiple_of(10);
        let mut seen = Vec::new();
        let mut score = |p: &FlowPolicy| {
            seen.push(weights(p));
            Ok([0.2, 0.9, 0.5][seen.len() - 1])
        };
        let out = train(&policy, &data, &s, &mut |_| true, Some(Checkpoints { at: &at, score: &mut score })).unwrap();
        assert_eq!(out.checkpoints, vec![(10, 0.2), (20, 0.9), (30, 0.5)]);
        assert_eq!(out.kept_step, Some(20));
        assert_ne!(seen[1], seen[2], "the weights changed between the checkpoints");
        assert_eq!(weights(&policy), seen[1]);
    }

    fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}");
        let scale = b.iter().fold(0f32, |m, x| m.max(x.abs())).max(1e-6);
        let err = a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
        assert!(err <= tol * scale, "{what}: max error {err} vs scale {scale}");
    }

    #[test]
    fn tanh_is_within_1e7_of_libm() {
        let mut worst = 0f32;
        for i in -200_000..=200_000 {
            let x = i as f32 * 1e-4;
            worst = worst.max((super::super::elementwise::tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 2e-7, "worst error {worst}");
        assert!(
            (super::super::elementwise::tanh(100.0) - 1.0).abs() < 1e-7
                && (super::super::elementwise::tanh(-100.0) + 1.0).abs() < 1e-7
        );
    }

    /// The two halves of a batch, each with the whole batch's weight sum, add up to the whole
    /// batch's loss and gradients (what the two-thread step relies on), and `loss_and_grads`,
    /// split or not, returns them.
    #[test]
    fn batch_halves_add_up_to_the_whole() {
        for kd in [0, 2] {
            let policy = small_policy(kd);
            let fast = FastTrainer::new(&policy).unwrap();
            let b = batch(40, kd);
            let wsum: f32 = b.w.iter().sum();
            let (l, g) = fast.partial(&b, wsum);
            let (l1, g1) = fast.partial(&b.rows(0, 13), wsum);
            let (l2, g2) = fast.partial(&b.rows(13, 40), wsum);
            assert!((l - (l1 + l2)).abs() <= 1e-5 * l.abs(), "{l} vs {l1} + {l2}");
            for ((a, x), y) in g.iter().zip(&g1).zip(&g2) {
                let sum: Vec<f32> = x.iter().zip(y).map(|(p, q)| p + q).collect();
                close(&sum, a, 1e-4, "halves");
            }
            let (ls, gs) = fast.loss_and_grads(&b);
            assert!((ls - l).abs() <= 1e-5 * l.abs());
            for (a, x) in g.iter().zip(&gs) {
                close(x, a, 1e-4, "loss_and_grads");
            }
        }
    }

    /// With a dropout mask the gradients are those of the masked network: central differences of
    /// the loss (step 0.01) agree with the hand-written backward pass, and a mask of ones changes
    /// nothing.
    #[test]
    fn dropout_gradients_match_finite_differences() {
        let policy = small_policy(2);
        let mut fast = FastTrainer::new(&policy).unwrap();
        let mut b = batch(8, 2);
        let (l_plain, g_plain) = fast.loss_and_grads(&b);
        b.drop = vec![1.0; 8 * 16 * 3];
        let (l_ones, g_ones) = fast.loss_and_grads(&b);
        assert!((l_plain - l_ones).abs() <= 1e-7 * l_plain.abs());
        for (a, x) in g_plain.iter().zip(&g_ones) {
            close(x, a, 1e-6, "mask of ones");
        }
        b.drop = dropout_mask(&mut Rng::new(4), 8 * 16 * 3, 0.3);
        assert!(b.drop.contains(&0.0) && b.drop.iter().any(|&m| m > 1.0));
        let (l_drop, grads) = fast.loss_and_grads(&b);
        assert!((l_drop - l_plain).abs() > 1e-4, "the mask changed nothing");
        // A few weights of the first layer, a block and the FiLM layer (which reaches the loss
        // only through the masked units).
        for (k, i) in [(INPUT, 7), (BLOCK0, 40), (BLOCK0 + 1, 3), (FILM, 11), (CTX1, 5)] {
            let h = 1e-2f32;
            let w0 = fast.layers[k].w[i];
            fast.layers[k].w[i] = w0 + h;
            let up = fast.loss_and_grads(&b).0;
            fast.layers[k].w[i] = w0 - h;
            let down = fast.loss_and_grads(&b).0;
            fast.layers[k].w[i] = w0;
            let numeric = (up - down) / (2.0 * h);
            let analytic = grads[2 * k][i];
            assert!(
                (numeric - analytic).abs() <= 2e-3 + 0.02 * analytic.abs(),
                "layer {k} weight {i}: numeric {numeric} vs analytic {analytic}"
            );
        }
    }

    /// The hand-written step computes candle's output, loss and gradients, and its AdamW
    /// update is candle's `AdamW::step`.
    #[test]
    fn fast_step_matches_candle_autograd_and_adamw() {
        for kd in [0, 2] {
            let policy = small_policy(kd);
            let b = batch(7, kd);
            let mut fast = FastTrainer::new(&policy).unwrap();
            let loss = candle_loss(&policy, &b, kd);
            let (fl, grads) = fast.loss_and_grads(&b);
            let cl = loss.to_scalar::<f32>().unwrap();
            assert!((fl - cl).abs() <= 1e-5 * cl.abs(), "loss {fl} vs candle {cl}");
            let store = loss.backward().unwrap();
            let data = policy.varmap.data().lock().unwrap();
            let names: Vec<String> = fast.named(&grads).unwrap().into_keys().collect();
            let named = fast.named(&grads).unwrap();
            for name in &names {
                let g = store.get(data[name].as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
                let ours = named[name].flatten_all().unwrap().to_vec1::<f32>().unwrap();
                close(&ours, &g, 1e-4, name);
            }
            drop(data);
            // One optimiser step on both sides, then the weights agree. Adam's first step is
            // lr * g / (|g| + eps): with eps 1e-8, a gradient component near rounding noise (the
            // two sides sum in different orders, and gemm's threading varies) can move by a
            // sizeable part of lr, so the comparison uses eps 1, which keeps the step within lr
            // times the gradient's error; the formula compared is the same.
            let params = ParamsAdamW { lr: 1e-2, beta1: 0.9, beta2: 0.95, eps: 1.0, weight_decay: 1e-3 };
            let mut opt = AdamW::new(policy.varmap.all_vars(), params).unwrap();
            opt.step(&store).unwrap();
            fast.adamw_step(grads, 1e-2, &AdamSettings { beta1: 0.9, beta2: 0.95, eps: 1.0, weight_decay: 1e-3 });
            let vals: Vec<Vec<f32>> = fast.params().iter().map(|p| p.to_vec()).collect();
            let after = fast.named(&vals).unwrap();
            let data = policy.varmap.data().lock().unwrap();
            for name in &names {
                let w = data[name].as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
                close(&after[name].flatten_all().unwrap().to_vec1::<f32>().unwrap(), &w, 1e-5, name);
            }
            drop(data);
            // And the forward pass matches candle's after the step.
            let out = fast.output(&b);
            let dev = Device::Cpu;
            let reference = policy
                .output(
                    &Tensor::from_slice(&b.xt, (7, 12), &dev).unwrap(),
                    &Tensor::from_slice(&b.t, (7, 1), &dev).unwrap(),
                    &Tensor::from_slice(&b.obs, (7, 10), &dev).unwrap(),
                    (kd > 0).then(|| Tensor::from_slice(&b.z, (7, kd), &dev).unwrap()).as_ref(),
                )
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            close(&out, &reference, 1e-5, "output after one step");
        }
    }

    /// The sampler counts the chunks it draws and those that reach the sampling bound: an output
    /// layer whose bias is far off every trained value saturates every chunk, a zero output layer
    /// (action prediction 0) none.
    #[test]
    fn saturated_chunks_are_counted() {
        let policy = small_policy(0);
        let (f0, f1) = ([0.1f32; 5], [0.2f32; 5]);
        let frames: [&[f32]; 2] = [&f0, &f1];
        let mut rng = Rng::new(4);
        let set_out = |w: f32, b: f32| {
            let data = policy.varmap.data().lock().unwrap();
            for (name, value) in [("out.weight", w), ("out.bias", b)] {
                let var = &data[name];
                var.set(&(var.zeros_like().unwrap() + f64::from(value)).unwrap()).unwrap();
            }
            drop(data);
            policy.weights_changed();
        };
        set_out(0.0, 1e3);
        for _ in 0..3 {
            policy.sample_chunk(&frames, 0, &[], &mut rng).unwrap();
        }
        assert_eq!(policy.chunk_counts(), (3, 3));
        set_out(0.0, 0.0);
        for _ in 0..2 {
            policy.sample_chunk(&frames, 0, &[], &mut rng).unwrap();
        }
        assert_eq!(policy.chunk_counts(), (5, 3));
    }
}

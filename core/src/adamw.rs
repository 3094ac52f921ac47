//! AdamW with candle's arithmetic (`candle_nn::AdamW::step`) on plain `f32` slices, for the
//! hand-written training steps of the policy and the reward model: decoupled weight decay on
//! every weight, bias-corrected moments, and optionally a moving average of the weights updated
//! in the same pass over memory.

/// AdamW constants (the learning rate changes per step).
pub(crate) struct AdamSettings {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
}

/// One weight tensor's share of an AdamW step: weights, gradient, moments and (optionally) the
/// weights' moving average.
pub(crate) struct AdamJob<'a> {
    pub p: &'a mut Vec<f32>,
    pub g: &'a [f32],
    /// A second part of the gradient, added to `g` as it is read.
    pub g2: Option<&'a [f32]>,
    pub m: &'a mut Vec<f32>,
    pub v: &'a mut Vec<f32>,
    pub e: Option<&'a mut [f32]>,
}

/// Step `t` (counted from 1) of AdamW at learning rate `lr` over `jobs`; each average (where a
/// job has one) becomes keep * average + take * new weight. Two threads (when there are two)
/// take half of the weights each.
pub(crate) fn step(jobs: &mut [AdamJob<'_>], a: &AdamSettings, lr: f64, t: i32, keep: f32, take: f32) {
    let k = AdamConsts::new(a, lr, t);
    // Split where half of the values lie before.
    let total: usize = jobs.iter().map(|j| j.p.len()).sum();
    let mut acc = 0;
    let cut = jobs
        .iter()
        .position(|j| {
            acc += j.p.len();
            2 * acc >= total
        })
        .map_or(jobs.len(), |i| i + 1);
    let (first, second) = jobs.split_at_mut(cut);
    let run = |part: &mut [AdamJob<'_>]| part.iter_mut().for_each(|j| apply(&k, j, keep, take));
    if crate::matmul::threads() > 1 {
        crate::matmul::join(|| run(first), || run(second));
    } else {
        run(first);
        run(second);
    }
}

/// The per-step constants of AdamW, in f32.
struct AdamConsts {
    scale_m: f32,
    scale_v: f32,
    b1: f32,
    b1c: f32,
    b2: f32,
    b2c: f32,
    decay: f32,
    lr: f32,
    eps: f32,
}

impl AdamConsts {
    fn new(a: &AdamSettings, lr: f64, t: i32) -> Self {
        Self {
            scale_m: (1.0 / (1.0 - a.beta1.powi(t))) as f32,
            scale_v: (1.0 / (1.0 - a.beta2.powi(t))) as f32,
            b1: a.beta1 as f32,
            b1c: (1.0 - a.beta1) as f32,
            b2: a.beta2 as f32,
            b2c: (1.0 - a.beta2) as f32,
            decay: (1.0 - lr * a.weight_decay) as f32,
            lr: lr as f32,
            eps: a.eps as f32,
        }
    }
}

crate::wide::wide_fn! {
    /// One job's AdamW update (and moving average), compiled for the widest vectors the CPU has.
    fn apply(k: &AdamConsts, j: &mut AdamJob<'_>, keep: f32, take: f32) {
        match j.g2 {
            Some(g2) => update(k, j.p, j.g.iter().zip(g2).map(|(a, b)| a + b), j.m, j.v, j.e.as_deref_mut(), keep, take),
            None => update(k, j.p, j.g.iter().copied(), j.m, j.v, j.e.as_deref_mut(), keep, take),
        }
    }
}

/// The AdamW update of weights `p` from gradient values `g`, with the moving average `e` when given.
#[inline(always)]
#[allow(clippy::inline_always, reason = "compiled into each build of `apply`, the wide ones included")]
#[allow(clippy::too_many_arguments, reason = "the parts of one AdamJob, split so `g` can be a sum")]
fn update(
    k: &AdamConsts,
    p: &mut [f32],
    g: impl Iterator<Item = f32>,
    m: &mut [f32],
    v: &mut [f32],
    e: Option<&mut [f32]>,
    keep: f32,
    take: f32,
) {
    let step = |pi: &mut f32, gi: f32, mi: &mut f32, vi: &mut f32| {
        *mi = *mi * k.b1 + gi * k.b1c;
        *vi = *vi * k.b2 + gi * gi * k.b2c;
        let adjusted = (*mi * k.scale_m) / ((*vi * k.scale_v).sqrt() + k.eps);
        *pi = *pi * k.decay - adjusted * k.lr;
    };
    let moments = p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut());
    match e {
        Some(e) => {
            for ((((pi, gi), mi), vi), ei) in moments.zip(e.iter_mut()) {
                step(pi, gi, mi, vi);
                *ei = *ei * keep + *pi * take;
            }
        }
        None => moments.for_each(|(((pi, gi), mi), vi)| step(pi, gi, mi, vi)),
    }
}

//! AdamW with candle's arithmetic (`candle_nn::AdamW::step`) on plain `f32` slices: decoupled
//! weight decay on every weight, bias-corrected moments, and optionally a moving average of the
//! weights updated in the same pass over memory. Every value is updated on its own, so the
//! work splits over any number of threads with the same bits.

use super::{Grads, Params};

/// AdamW constants (the learning rate changes per step).
#[derive(Clone, Copy, Debug)]
pub struct AdamSettings {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    pub weight_decay: f64,
}

/// The optimiser state of one network: moments, step count and (optionally) the moving average
/// of the weights.
pub struct AdamW {
    pub settings: AdamSettings,
    m: Grads,
    v: Grads,
    t: i32,
    /// The weights' moving average, when kept.
    pub ema: Option<Grads>,
}

impl AdamW {
    /// Fresh state for `p`; with `ema`, the average starts at the current weights.
    pub fn new(p: &Params, settings: AdamSettings, ema: bool) -> Self {
        Self { settings, m: p.zeros_like(), v: p.zeros_like(), t: 0, ema: ema.then(|| p.values().to_vec()) }
    }

    /// The moments and the step count (for a training snapshot).
    pub fn moments(&self) -> (&Grads, &Grads, i32) {
        (&self.m, &self.v, self.t)
    }

    /// Puts back moments and a step count that [`Self::moments`] gave, laid out as these.
    pub fn restore(&mut self, m: Grads, v: Grads, t: i32) -> crate::Result<()> {
        let fits = |a: &Grads, b: &Grads| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.len() == y.len());
        if !fits(&m, &self.m) || !fits(&v, &self.v) {
            return Err(crate::Error::Internal("optimiser state laid out unlike the network's"));
        }
        (self.m, self.v, self.t) = (m, v, t);
        Ok(())
    }

    /// One step at `lr` from `grads` (laid out as `p`'s values); with a moving average, each
    /// average value becomes keep * average + take * new weight.
    pub fn step(&mut self, p: &mut Params, grads: &Grads, lr: f64, keep: f32, take: f32) {
        self.t += 1;
        let mut ema = self.ema.as_mut().map(|e| e.iter_mut());
        let mut jobs: Vec<AdamJob<'_>> = Vec::with_capacity(grads.len());
        for (((w, g), m), v) in p.values_mut().iter_mut().zip(grads).zip(&mut self.m).zip(&mut self.v) {
            let e = ema.as_mut().and_then(Iterator::next).map(Vec::as_mut_slice);
            jobs.push(AdamJob { p: w, g, m, v, e });
        }
        adamw_step(&mut jobs, &self.settings, lr, self.t, keep, take);
    }
}

/// One weight tensor's share of an AdamW step: weights, gradient, moments and (optionally) the
/// weights' moving average.
pub(crate) struct AdamJob<'a> {
    pub p: &'a mut [f32],
    pub g: &'a [f32],
    pub m: &'a mut [f32],
    pub v: &'a mut [f32],
    pub e: Option<&'a mut [f32]>,
}

/// Values per piece of work when the step is shared out over threads.
const PIECE: usize = 1 << 14;

/// Step `t` (counted from 1) of AdamW at learning rate `lr` over `jobs`; each average (where a
/// job has one) becomes keep * average + take * new weight. The values are cut into pieces of
/// [`PIECE`] and the pieces shared out over the threads ([`super::parallel`]).
pub(crate) fn adamw_step(jobs: &mut [AdamJob<'_>], a: &AdamSettings, lr: f64, t: i32, keep: f32, take: f32) {
    let k = AdamConsts::new(a, lr, t);
    let mut pieces: Vec<AdamJob<'_>> = Vec::new();
    for j in jobs.iter_mut() {
        let mut e = j.e.as_deref_mut().map(|e| e.chunks_mut(PIECE));
        let parts = j.p.chunks_mut(PIECE).zip(j.g.chunks(PIECE)).zip(j.m.chunks_mut(PIECE).zip(j.v.chunks_mut(PIECE)));
        for ((p, g), (m, v)) in parts {
            let e = e.as_mut().and_then(Iterator::next);
            pieces.push(AdamJob { p, g, m, v, e });
        }
    }
    super::parallel::for_each_mut(&mut pieces, &|j| apply(&k, j, keep, take));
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
        let step = |pi: &mut f32, gi: f32, mi: &mut f32, vi: &mut f32| {
            *mi = *mi * k.b1 + gi * k.b1c;
            *vi = *vi * k.b2 + gi * gi * k.b2c;
            let adjusted = (*mi * k.scale_m) / ((*vi * k.scale_v).sqrt() + k.eps);
            *pi = *pi * k.decay - adjusted * k.lr;
        };
        let moments = j.p.iter_mut().zip(j.g).zip(j.m.iter_mut()).zip(j.v.iter_mut());
        match j.e.as_deref_mut() {
            Some(e) => {
                for ((((pi, gi), mi), vi), ei) in moments.zip(e.iter_mut()) {
                    step(pi, *gi, mi, vi);
                    *ei = *ei * keep + *pi * take;
                }
            }
            None => moments.for_each(|(((pi, gi), mi), vi)| step(pi, *gi, mi, vi)),
        }
    }
}

//! The gradient test of every layer and every network declared with them: for random small
//! configurations, the forward pass and the gradients of the buffer path ([`Tape`]) equal
//! candle's forward pass and autograd ([`CandleOps`]). A new layer is its file plus a case here;
//! a new network, a test of its own module that uses the helpers here (as `policy::net` does).

use candle_core::{Device, Tensor, Var as CandleVar};

use super::{
    Add, Attention, AttnMask, Buf, CandleParams, Columns, Concat, Dot, Embedding, FilmGelu, Gelu, Layer, LayerNorm,
    Linear, Ops, Params, Position, Relu, Reshape, Rows, SinCos, Stack, Tape,
};
use crate::rng::Rng;

/// Relative tolerance of a layer's comparison (to the largest magnitude of the reference): the
/// f32 rounding of different summation orders, and GELU's tanh (within 2e-7 of libm's in
/// absolute terms, `kernels::tanh`), which the FiLM + GELU layer's gradients carry to about 2e-5.
pub(crate) const LAYER_TOL: f32 = 5e-5;
/// Relative tolerance of a network's comparison: GELU's tanh (within 2e-7 of libm's, see
/// `kernels::tanh`) and the summation orders add up over the layers.
pub(crate) const NET_TOL: f32 = 1e-4;

pub(crate) fn draw(rng: &mut Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.normal() as f32).collect()
}

/// `a` equals `b` within `tol` times b's largest magnitude; a gradient that is zero in exact
/// arithmetic (a key bias under softmax, say) is compared against a floor of 1e-3 instead.
pub(crate) fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    let scale = b.iter().fold(0f32, |m, x| m.max(x.abs())).max(1e-3);
    let err = a.iter().zip(b).fold(0f32, |m, (x, y)| m.max((x - y).abs()));
    assert!(err <= tol * scale, "{what}: max error {err} against scale {scale}");
}

/// Every weight's gradient on the tape (`ours`, laid out as `params`) equals candle's in `store`
/// (zero where candle has none) within `tol`.
pub(crate) fn grads_match(
    params: &Params,
    cp: &CandleParams,
    ours: &super::Grads,
    store: &candle_core::backprop::GradStore,
    tol: f32,
    what: &str,
) {
    for ((var, g), spec) in cp.vars().iter().zip(ours).zip(params.specs()) {
        let theirs = store.get(var.as_tensor()).map_or_else(|| vec![0.0; g.len()], flat);
        close(g, &theirs, tol, &format!("{what}: gradient of {}", spec.name));
    }
}

pub(crate) fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().and_then(|t| t.to_vec1::<f32>()).expect("an f32 tensor")
}

/// Runs `f` (a forward pass over [`Ops`] from the given inputs) on a tape and in candle, with
/// loss = sum(y * r) for a random r, and compares the output, every weight's gradient and every
/// input's gradient.
fn compare(what: &str, params: &Params, inputs: &[Buf], rng: &mut Rng, f: &dyn Fn(&mut Run<'_>)) {
    // The tape's side.
    let mut tape = Tape::new(params, true);
    let mut vars: Vec<super::Var> = inputs.iter().map(|b| tape.leaf(b.data.clone(), b.cols)).collect();
    let n_inputs = vars.len();
    f(&mut |layer, xs| {
        let args: Vec<&super::Var> = xs.iter().map(|&i| &vars[i]).collect();
        let v = layer.on_tape(&mut tape, &args);
        vars.push(v);
        vars.len() - 1
    });
    let out = *vars.last().expect("an output");
    let y = tape.value(out).clone();
    let r = draw(rng, y.data.len());
    let (grads, node_grads) = tape.backward_to(out, r.clone());
    // candle's side.
    let cp = CandleParams::new(params).expect("weights as tensors");
    let leaves: Vec<CandleVar> = inputs
        .iter()
        .map(|b| {
            CandleVar::from_tensor(&Tensor::from_slice(&b.data, (b.rows(), b.cols), &Device::Cpu).expect("input"))
                .expect("var")
        })
        .collect();
    let mut ts: Vec<Tensor> = leaves.iter().map(|v| v.as_tensor().clone()).collect();
    f(&mut |layer, xs| {
        let args: Vec<&Tensor> = xs.iter().map(|&i| &ts[i]).collect();
        let t = layer.in_candle(&cp, &args);
        ts.push(t);
        ts.len() - 1
    });
    let yc = ts.last().expect("an output").clone();
    close(&y.data, &flat(&yc), LAYER_TOL, &format!("{what}: output"));
    let rt = Tensor::from_slice(&r, yc.dims(), &Device::Cpu).expect("r");
    let store = (yc * rt).and_then(|p| p.sum_all()).and_then(|l| l.backward()).expect("candle's backward pass");
    grads_match(params, &cp, &grads, &store, LAYER_TOL, what);
    for (i, leaf) in leaves.iter().enumerate().take(n_inputs) {
        let theirs = store.get(leaf.as_tensor()).map_or_else(|| vec![0.0; inputs[i].data.len()], flat);
        let ours = node_grads[i].clone().unwrap_or_else(|| vec![0.0; inputs[i].data.len()]);
        close(&ours, &theirs, LAYER_TOL, &format!("{what}: gradient of input {i}"));
    }
}

/// Applies a layer to the values of the given indices and returns its output's index.
type Run<'a> = dyn FnMut(&dyn DynLayer, &[usize]) -> usize + 'a;

/// A layer applied through either backend (object-safe, for `compare`).
trait DynLayer {
    fn on_tape(&self, tape: &mut Tape<'_>, xs: &[&super::Var]) -> super::Var;
    fn in_candle(&self, p: &CandleParams, xs: &[&Tensor]) -> Tensor;
}

impl<L: Layer + Clone + 'static> DynLayer for L {
    fn on_tape(&self, tape: &mut Tape<'_>, xs: &[&super::Var]) -> super::Var {
        tape.apply(self.clone(), xs).expect("the tape's layers do not fail")
    }
    fn in_candle(&self, p: &CandleParams, xs: &[&Tensor]) -> Tensor {
        self.candle(p, xs).expect("candle's forward pass")
    }
}

pub(crate) fn random_params(p: &mut Params, rng: &mut Rng) {
    for v in p.values_mut() {
        for x in v.iter_mut() {
            *x = 0.5 * rng.normal() as f32;
        }
    }
}

#[test]
fn every_layer_matches_candle_autograd() {
    let mut rng = Rng::new(2024);
    for case in 0..12 {
        let rows = 1 + rng.below(9); // both the few-row and the gemm path of Linear
        let (a, b) = (1 + rng.below(7), 1 + rng.below(7));
        // Linear, then GELU.
        let mut p = Params::new();
        let lin = Linear::new(&mut p, "lin", a, b);
        random_params(&mut p, &mut rng);
        let x = Buf::new(draw(&mut rng, rows * a), a);
        compare(&format!("linear {case}"), &p, std::slice::from_ref(&x), &mut rng, &|run| {
            run(&lin, &[0]);
        });
        compare(&format!("gelu {case}"), &Params::new(), std::slice::from_ref(&x), &mut rng, &|run| {
            run(&Gelu, &[0]);
        });
        // Layer norm, its inputs off centre so the mean matters.
        let mut p = Params::new();
        let ln = LayerNorm::new(&mut p, "ln", a + 2);
        random_params(&mut p, &mut rng);
        let xl = Buf::new(draw(&mut rng, rows * (a + 2)).iter().map(|v| 2.0 * v + 0.7).collect(), a + 2);
        compare(&format!("layer norm {case}"), &p, &[xl], &mut rng, &|run| {
            run(&ln, &[0]);
        });
        // FiLM of block k of nb, then GELU.
        let nb = 1 + rng.below(3);
        let k = rng.below(nb);
        let u = Buf::new(draw(&mut rng, rows * b), b);
        let film = Buf::new(draw(&mut rng, rows * 2 * b * nb), 2 * b * nb);
        compare(&format!("film+gelu {case}"), &Params::new(), &[u.clone(), film], &mut rng, &|run| {
            run(&FilmGelu { k }, &[0, 1]);
        });
        // Concat of two or three inputs.
        let c = Buf::new(draw(&mut rng, rows * 3), 3);
        compare(&format!("concat {case}"), &Params::new(), &[x.clone(), u.clone(), c], &mut rng, &|run| {
            run(&Concat, &[0, 1, 2]);
        });
        // Add, Columns and Reshape.
        compare(
            &format!("add {case}"),
            &Params::new(),
            &[x.clone(), Buf::new(draw(&mut rng, rows * a), a)],
            &mut rng,
            &|run| {
                run(&Add, &[0, 1]);
            },
        );
        let start = rng.below(a);
        let len = 1 + rng.below(a - start);
        compare(&format!("columns {case}"), &Params::new(), std::slice::from_ref(&x), &mut rng, &|run| {
            run(&Columns { start, len }, &[0]);
        });
        let xr = Buf::new(draw(&mut rng, rows * 6), 6);
        compare(&format!("reshape {case}"), &Params::new(), &[xr], &mut rng, &|run| {
            run(&Reshape { cols: [1, 2, 3][case % 3] }, &[0]);
        });
        // Stack and Position over n sequences.
        let (n, ta, tb, d) = (1 + rng.below(3), 1 + rng.below(3), 1 + rng.below(4), 2 + rng.below(4));
        let (sa, sb) = (Buf::new(draw(&mut rng, n * ta * d), d), Buf::new(draw(&mut rng, n * tb * d), d));
        compare(&format!("stack {case}"), &Params::new(), &[sa.clone(), sb], &mut rng, &|run| {
            run(&Stack { n }, &[0, 1]);
        });
        let mut p = Params::new();
        let pos = Position::new(&mut p, "pos", ta, d);
        random_params(&mut p, &mut rng);
        compare(&format!("position {case}"), &p, &[sa], &mut rng, &|run| {
            run(&pos, &[0]);
        });
        // Attention with each mask; Memory with fewer keys than queries plus one.
        let heads = 1 + rng.below(3);
        let d = heads * (1 + rng.below(4));
        let tq = 1 + rng.below(5);
        for (mask, tk) in
            [(AttnMask::Full, 1 + rng.below(5)), (AttnMask::Causal, tq), (AttnMask::Memory, (tq + 1).min(3))]
        {
            let q = Buf::new(draw(&mut rng, n * tq * d), d);
            let k = Buf::new(draw(&mut rng, n * tk * d), d);
            let v = Buf::new(draw(&mut rng, n * tk * d), d);
            compare(&format!("attention {mask:?} {case}"), &Params::new(), &[q, k, v], &mut rng, &|run| {
                run(&Attention::equal(heads, tq, tk, mask), &[0, 1, 2]);
            });
        }
        // Self-attention over packed sequences of their own lengths, the reward model's mask.
        let lens: Vec<usize> = (0..=rng.below(3)).map(|_| 1 + rng.below(6)).collect();
        let total: usize = lens.iter().sum();
        let window = [None, Some(0), Some(2)][case % 3];
        let qkv: Vec<Buf> = (0..3).map(|_| Buf::new(draw(&mut rng, total * d), d)).collect();
        compare(&format!("packed attention {window:?} {case}"), &Params::new(), &qkv, &mut rng, &|run| {
            run(&Attention::packed(heads, lens.clone(), AttnMask::Prefixed { window }), &[0, 1, 2]);
        });
        // ReLU, Rows from two inputs (repeats, any order), a Lookup of a table, and Dot.
        compare(&format!("relu {case}"), &Params::new(), std::slice::from_ref(&x), &mut rng, &|run| {
            run(&Relu, &[0]);
        });
        let other = Buf::new(draw(&mut rng, 3 * a), a);
        let from: Vec<(usize, usize)> =
            (0..=rng.below(8)).map(|k| if k % 2 == 0 { (0, rng.below(rows)) } else { (1, rng.below(3)) }).collect();
        compare(&format!("rows {case}"), &Params::new(), &[x.clone(), other], &mut rng, &|run| {
            run(&Rows { from: from.clone() }, &[0, 1]);
        });
        let mut p = Params::new();
        let table = Embedding::new(&mut p, "table", 4, a);
        random_params(&mut p, &mut rng);
        let index: Vec<usize> = (0..rows).map(|_| rng.below(4)).collect();
        compare(&format!("lookup and dot {case}"), &p, std::slice::from_ref(&x), &mut rng, &|run| {
            let t = run(&table.at(index.clone()), &[]);
            run(&Dot, &[0, t]);
        });
        // SinCos of a time column.
        let t = Buf::new((0..rows).map(|_| rng.unit() as f32).collect(), 1);
        let dim = 2 * (1 + rng.below(4));
        compare(&format!("sincos {case}"), &Params::new(), &[t], &mut rng, &|run| {
            run(&SinCos::new(dim), &[0]);
        });
    }
}

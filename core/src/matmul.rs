//! Matrix products on plain row-major `f32` slices for the hand-written training steps: straight
//! into gemm (the library candle's CPU matmul calls) on native targets, so a step neither copies
//! its operands into tensors nor copies the product back out; through candle on wasm, where gemm
//! is not a dependency.

/// A row-major matrix as stored, used as itself or transposed.
#[derive(Clone, Copy)]
pub(crate) struct Mat<'a> {
    pub data: &'a [f32],
    /// Rows and columns of the stored matrix.
    pub rows: usize,
    pub cols: usize,
    /// Use the transpose.
    pub t: bool,
}

impl<'a> Mat<'a> {
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self { data, rows, cols, t: false }
    }

    /// The transpose (no copy).
    pub fn t(self) -> Self {
        Self { t: !self.t, ..self }
    }

    /// Rows and columns of the matrix as used.
    pub fn dims(&self) -> (usize, usize) {
        if self.t { (self.cols, self.rows) } else { (self.rows, self.cols) }
    }

    /// Entry (i, j) of the matrix as used.
    #[inline]
    pub fn at(&self, i: usize, j: usize) -> f32 {
        if self.t { self.data[j * self.cols + i] } else { self.data[i * self.cols + j] }
    }
}

/// dst (m, n) = a (m, k) b (k, n), or dst += a b when `accumulate`; dst is row-major.
///
/// Panics when the shapes disagree or a slice's length is not its shape's: the callers size every
/// buffer from the network's configuration, so that is a bug in the caller, never bad input.
pub(crate) fn matmul(dst: &mut [f32], accumulate: bool, a: Mat<'_>, b: Mat<'_>) {
    let ((m, k), (k2, n)) = (a.dims(), b.dims());
    assert!(k == k2, "matmul: inner dimensions {k} and {k2} differ");
    assert!(dst.len() == m * n, "matmul: destination holds {} values, not {m} x {n}", dst.len());
    assert!(
        a.data.len() == a.rows * a.cols && b.data.len() == b.rows * b.cols,
        "matmul: operand size differs from its shape"
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            dst.fill(0.0);
        }
        return;
    }
    imp::matmul(dst, accumulate, a, b, (m, n, k));
}

/// a (m, k) b (k, n) as a new row-major buffer: [`matmul`] into a destination that is written,
/// never read, so it is not zeroed first (a weight gradient's memset was 4% of a policy step).
pub(crate) fn product(a: Mat<'_>, b: Mat<'_>) -> Vec<f32> {
    let ((m, k), (k2, n)) = (a.dims(), b.dims());
    assert!(k == k2, "matmul: inner dimensions {k} and {k2} differ");
    assert!(
        a.data.len() == a.rows * a.cols && b.data.len() == b.rows * b.cols,
        "matmul: operand size differs from its shape"
    );
    if m == 0 || n == 0 || k == 0 {
        return vec![0.0; m * n];
    }
    imp::product(a, b, (m, n, k))
}

/// A dense layer: x (rows, n_in) times W^T (W stored (n_out, n_in)) plus the bias b (n_out).
pub(crate) fn linear(w: &[f32], b: &[f32], x: &[f32], rows: usize) -> Vec<f32> {
    let (n_out, n_in) = (b.len(), w.len() / b.len().max(1));
    let mut y = Vec::with_capacity(rows * n_out);
    for _ in 0..rows {
        y.extend_from_slice(b);
    }
    matmul(&mut y, true, Mat::new(x, rows, n_in), Mat::new(w, n_out, n_in).t());
    y
}

crate::wide::wide_fn! {
    /// [`linear`] for a few rows (a single sample, a short text): weight row by weight row, a dot
    /// product with each row of x, so each weight is read once (gemm would first copy the whole
    /// matrix into its packed layout).
    pub(crate) fn few_rows(w: &[f32], b: &[f32], x: &[f32], rows: usize) -> Vec<f32> {
        let (n_out, n_in) = (b.len(), w.len() / b.len().max(1));
        let mut y = vec![0f32; rows * n_out];
        for (o, (wr, bo)) in w.chunks_exact(n_in.max(1)).zip(b).enumerate() {
            for (r, xr) in x.chunks_exact(n_in.max(1)).enumerate() {
                y[r * n_out + o] = bo + crate::nnutil::dot(wr, xr);
            }
        }
        y
    }
}

/// Gradients of a dense layer (weights `w`, `n_out` outputs) from dy (rows, n_out) and its input
/// x: dW = dy^T x, db = the column sums of dy, and dx = dy W when `need_dx`.
pub(crate) fn linear_back(
    w: &[f32],
    n_out: usize,
    dy: &[f32],
    x: &[f32],
    rows: usize,
    need_dx: bool,
) -> (Vec<f32>, Vec<f32>, Option<Vec<f32>>) {
    let n_in = w.len() / n_out.max(1);
    let dym = Mat::new(dy, rows, n_out);
    let dw = product(dym.t(), Mat::new(x, rows, n_in));
    let db = column_sums(dy, n_out);
    let dx = need_dx.then(|| product(dym, Mat::new(w, n_out, n_in)));
    (dw, db, dx)
}

crate::wide::wide_fn! {
    /// The sums over rows of x (rows, n), in row order.
    fn column_sums(x: &[f32], n: usize) -> Vec<f32> {
        let mut sums = vec![0f32; n];
        for row in x.chunks_exact(n.max(1)) {
            sums.iter_mut().zip(row).for_each(|(s, v)| *s += v);
        }
        sums
    }
}

/// Runs `f` with every matrix product inside it on the calling thread alone (a part of a batch
/// run outside a rayon task computes what it would compute inside one).
pub(crate) fn serial<R>(f: impl FnOnce() -> R) -> R {
    imp::serial(f)
}

#[cfg(not(target_arch = "wasm32"))]
mod imp {
    use super::Mat;

    use std::cell::Cell;

    thread_local! {
        static SERIAL: Cell<bool> = const { Cell::new(false) };
    }

    pub(super) fn threads() -> usize {
        if SERIAL.get() || rayon::current_thread_index().is_some() { 1 } else { candle_core::utils::get_num_threads() }
    }

    pub(super) fn serial<R>(f: impl FnOnce() -> R) -> R {
        let before = SERIAL.replace(true);
        let r = f();
        SERIAL.set(before);
        r
    }

    /// (row stride, column stride) of `x` as used.
    fn strides(x: &Mat<'_>) -> (isize, isize) {
        let (rs, cs) = (x.cols as isize, 1);
        if x.t { (cs, rs) } else { (rs, cs) }
    }

    pub(super) fn matmul(dst: &mut [f32], accumulate: bool, a: Mat<'_>, b: Mat<'_>, (m, n, k): (usize, usize, usize)) {
        // SAFETY: `super::matmul` checked that dst holds m x n values and that each operand holds
        // its stored rows x cols; dst is borrowed mutably, so it aliases neither operand.
        #[allow(unsafe_code)]
        unsafe {
            gemm_into(dst.as_mut_ptr(), accumulate, a, b, (m, n, k));
        }
    }

    pub(super) fn product(a: Mat<'_>, b: Mat<'_>, (m, n, k): (usize, usize, usize)) -> Vec<f32> {
        let mut dst = Vec::<f32>::with_capacity(m * n);
        // SAFETY: `super::product` checked the operands' sizes and that m, n and k are non-zero.
        // With `accumulate` false gemm runs with alpha 0, and its alpha-0 path (gemm-common's
        // `alpha_status == 0`) stores every one of the m x n entries without reading it; later
        // depth blocks read only entries the first one stored. So all m x n are initialised
        // before `set_len`.
        #[allow(unsafe_code)]
        unsafe {
            gemm_into(dst.as_mut_ptr(), false, a, b, (m, n, k));
            dst.set_len(m * n);
        }
        dst
    }

    /// dst (m, n, row-major, m x n writable values) = a b, or += a b when `accumulate`.
    #[allow(unsafe_code)]
    unsafe fn gemm_into(dst: *mut f32, accumulate: bool, a: Mat<'_>, b: Mat<'_>, (m, n, k): (usize, usize, usize)) {
        let threads = threads();
        let par = if threads > 1 { gemm::Parallelism::Rayon(threads) } else { gemm::Parallelism::None };
        let ((a_rs, a_cs), (b_rs, b_cs)) = (strides(&a), strides(&b));
        // SAFETY: the caller gives m x n writable values at dst and operands that hold their
        // stored rows x cols, so every offset gemm forms from these dimensions and strides stays
        // inside them; dst aliases neither operand.
        unsafe {
            gemm::gemm(
                m,
                n,
                k,
                dst,
                1,
                n as isize,
                accumulate,
                a.data.as_ptr(),
                a_cs,
                a_rs,
                b.data.as_ptr(),
                b_cs,
                b_rs,
                1.0,
                1.0,
                false,
                false,
                false,
                par,
            );
        }
    }
}

#[cfg(target_arch = "wasm32")]
mod imp {
    use candle_core::{Device, Tensor};

    use super::Mat;

    pub(super) fn serial<R>(f: impl FnOnce() -> R) -> R {
        f()
    }

    fn tensor(x: &Mat<'_>) -> candle_core::Result<Tensor> {
        let t = Tensor::from_slice(&x.data[..x.rows * x.cols], (x.rows, x.cols), &Device::Cpu)?;
        if x.t { t.t() } else { Ok(t) }
    }

    pub(super) fn matmul(dst: &mut [f32], accumulate: bool, a: Mat<'_>, b: Mat<'_>, _: (usize, usize, usize)) {
        let product = tensor(&a).and_then(|a| a.matmul(&tensor(&b)?)).and_then(|p| p.flatten_all()?.to_vec1::<f32>());
        // The shapes were checked by the caller, so candle has nothing left to refuse.
        let p = product.unwrap_or_else(|e| panic!("matmul: {e}"));
        if accumulate {
            dst.iter_mut().zip(&p).for_each(|(d, v)| *d += v);
        } else {
            dst.copy_from_slice(&p);
        }
    }

    pub(super) fn product(a: Mat<'_>, b: Mat<'_>, dims: (usize, usize, usize)) -> Vec<f32> {
        let mut dst = vec![0.0; dims.0 * dims.1];
        matmul(&mut dst, false, a, b, dims);
        dst
    }
}

#[cfg(test)]
mod tests {
    use super::{Mat, matmul, product};

    /// Every transpose combination against the triple loop, with and without accumulation.
    #[test]
    fn matches_the_triple_loop() {
        let (m, n, k) = (5, 7, 3);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.91).cos()).collect();
        let at: Vec<f32> = (0..m * k).map(|i| a[(i % m) * k + i / m]).collect();
        let bt: Vec<f32> = (0..k * n).map(|i| b[(i % k) * n + i / k]).collect();
        let want: Vec<f32> =
            (0..m * n).map(|i| (0..k).map(|j| a[(i / n) * k + j] * b[j * n + i % n]).sum::<f32>()).collect();
        for (ma, mb) in [
            (Mat::new(&a, m, k), Mat::new(&b, k, n)),
            (Mat::new(&at, k, m).t(), Mat::new(&b, k, n)),
            (Mat::new(&a, m, k), Mat::new(&bt, n, k).t()),
            (Mat::new(&at, k, m).t(), Mat::new(&bt, n, k).t()),
        ] {
            let mut dst = vec![1.0; m * n];
            matmul(&mut dst, false, ma, mb);
            assert!(dst.iter().zip(&want).all(|(d, w)| (d - w).abs() < 1e-5), "{dst:?} vs {want:?}");
            matmul(&mut dst, true, ma, mb);
            assert!(dst.iter().zip(&want).all(|(d, w)| (d - 2.0 * w).abs() < 1e-5));
            let p = product(ma, mb);
            assert!(p.len() == m * n && p.iter().zip(&want).all(|(d, w)| (d - w).abs() < 1e-5), "{p:?}");
        }
    }
}

//! Work shared out over threads so that the result does not depend on how many there are: a
//! batch is cut into parts by its size alone ([`parts`]), each part's gradients are computed on
//! whichever thread is free, and they are added in part order ([`sum_in_order`]).
//!
//! Inside a part the matrix products run on one thread (`crate::matmul::threads` is 1 inside a
//! rayon task), so a part's arithmetic is the same wherever it runs.

use std::ops::Range;

/// Rows per part of a training batch.
pub const PART_ROWS: usize = 128;

/// The parts of a batch of `rows` rows: consecutive ranges of [`PART_ROWS`] (the last one
/// shorter), whatever the number of threads.
pub fn parts(rows: usize) -> Vec<Range<usize>> {
    (0..rows.div_ceil(PART_ROWS).max(1)).map(|i| i * PART_ROWS..((i + 1) * PART_ROWS).min(rows)).collect()
}

/// `f` of every item, in item order, on the current pool's threads.
pub fn map<T: Sync, R: Send>(items: &[T], f: &(dyn Fn(&T) -> R + Sync)) -> Vec<R> {
    imp::map(items, f)
}

/// `f` on every item, on the current pool's threads.
pub fn for_each_mut<T: Send>(items: &mut [T], f: &(dyn Fn(&mut T) + Sync)) {
    imp::for_each_mut(items, f);
}

/// The sum of `parts` (each laid out alike: one vector per weight), added in part order, the
/// weights shared out over the threads.
pub fn sum_in_order(mut parts: Vec<super::Grads>) -> super::Grads {
    if parts.len() < 2 {
        return parts.pop().unwrap_or_default();
    }
    let rest = parts.split_off(1);
    let mut total = parts.pop().unwrap_or_default();
    let mut jobs: Vec<(usize, &mut Vec<f32>)> = total.iter_mut().enumerate().collect();
    for_each_mut(&mut jobs, &|(k, acc)| {
        for p in &rest {
            crate::wide::add_into(acc, &p[*k]);
        }
    });
    total
}

#[cfg(not(target_arch = "wasm32"))]
mod imp {
    use rayon::prelude::*;

    /// Threads the current rayon pool has (the experiment gives each job a pool of one).
    fn threads() -> usize {
        rayon::current_num_threads()
    }

    pub(super) fn map<T: Sync, R: Send>(items: &[T], f: &(dyn Fn(&T) -> R + Sync)) -> Vec<R> {
        if threads() < 2 || items.len() < 2 {
            // The same single-threaded products as inside a rayon task.
            return crate::matmul::serial(|| items.iter().map(f).collect());
        }
        items.par_iter().with_max_len(1).map(f).collect()
    }

    pub(super) fn for_each_mut<T: Send>(items: &mut [T], f: &(dyn Fn(&mut T) + Sync)) {
        if threads() < 2 || items.len() < 2 {
            items.iter_mut().for_each(f);
        } else {
            items.par_iter_mut().for_each(f);
        }
    }
}

#[cfg(target_arch = "wasm32")]
mod imp {
    pub(super) fn map<T: Sync, R: Send>(items: &[T], f: &(dyn Fn(&T) -> R + Sync)) -> Vec<R> {
        crate::matmul::serial(|| items.iter().map(f).collect())
    }

    pub(super) fn for_each_mut<T: Send>(items: &mut [T], f: &(dyn Fn(&mut T) + Sync)) {
        items.iter_mut().for_each(f);
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn parts_cover_the_batch_by_its_size_alone() {
        assert_eq!(super::parts(256), vec![0..128, 128..256]);
        assert_eq!(
            super::parts(1000),
            vec![0..128, 128..256, 256..384, 384..512, 512..640, 640..768, 768..896, 896..1000]
        );
        assert_eq!(super::parts(70), vec![0..70]);
        assert_eq!(super::parts(5), vec![0..5]);
        assert_eq!(super::parts(0), vec![0..0]);
    }
}

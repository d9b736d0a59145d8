//! The inner kernel of the normal equations: `A += G^T G` for one block of gathered rows.
//!
//! `G` is `rows x cols`, stored row by row (row `k` at `g[k * stride..][..cols]`); `A`
//! is `cols x cols`, column-major. The product is nalgebra's `gemm`, which hands matrices of
//! this size to matrixmultiply: cache-blocked micro-kernels that use the CPU's vector units
//! (AVX and FMA where present, detected at run time). Sums over the rows then come in the
//! kernel's order, not row by row: results agree with a plain loop to rounding.

use nalgebra::{DMatrixView, DMatrixViewMut};

/// `acc += G^T G` (the whole square, both triangles).
pub fn add_gram(g: &[f64], stride: usize, rows: usize, cols: usize, acc: &mut [f64]) {
    if rows == 0 || cols == 0 {
        return;
    }
    let gm = DMatrixView::from_slice_with_strides(g, rows, cols, stride, 1);
    let gt = DMatrixView::from_slice_with_strides(g, cols, rows, 1, stride);
    let mut a = DMatrixViewMut::from_slice(acc, cols, cols);
    a.gemm(1.0, &gt, &gm, 1.0);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kernel_adds_g_transpose_g() {
        let (rows, cols, stride) = (13, 9, 11);
        let g: Vec<f64> = (0..rows * stride)
            .map(|k| ((k * 37 % 101) as f64 - 50.0) / 7.0)
            .collect();
        let mut acc: Vec<f64> = (0..cols * cols).map(|k| k as f64).collect();
        add_gram(&g, stride, rows, cols, &mut acc);
        for a in 0..cols {
            for c in 0..cols {
                let dot: f64 = (0..rows)
                    .map(|k| g[k * stride + a] * g[k * stride + c])
                    .sum();
                let want = (c * cols + a) as f64 + dot;
                let got = acc[c * cols + a];
                assert!(
                    (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                    "({a},{c}): {got} vs {want}"
                );
            }
        }
    }
}

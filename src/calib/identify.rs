//! Identifiability from the Jacobian: eigen-decomposition of the column-scaled normal matrix
//! `D^-1 J^T J D^-1` (its eigenvalues are the squared singular values of the column-scaled
//! Jacobian). Zero columns are parameters the data cannot see; each further null direction is a
//! group of linearly dependent parameters. Columns are taken in order of preference (encoder,
//! tool, then DH parameters in table order); one that adds no rank is dropped and, with the
//! columns its null vector involves, forms a group. What remains is the recommended selection. Scaling by column norms makes the test independent of units.

use nalgebra::{DMatrix, SymmetricEigen};

/// Singular values below this fraction of the largest count as zero.
pub const RANK_TOL: f64 = 1e-7;
/// A parameter belongs to a dependency when its weight in the null vector exceeds this.
const GROUP_WEIGHT: f64 = 0.05;
/// Two estimates this correlated (in magnitude) are told apart only weakly by the data: the
/// analysis names them (the pose-dependent terms and the offsets or twists of their joints,
/// over a narrow joint range, are the usual pair).
pub const STRONG_CORRELATION: f64 = 0.9;

/// What the Jacobian says about a selection.
#[derive(Debug, Clone, PartialEq)]
pub struct Identifiability {
    /// Numerical rank of the scaled Jacobian.
    pub rank: usize,
    /// Largest over smallest singular value of the scaled Jacobian (over the identifiable part
    /// when some columns are zero; infinite when a dependency remains).
    pub condition_number: f64,
    pub singular_values: Vec<f64>,
    /// Variables whose Jacobian column is zero.
    pub unidentifiable: Vec<usize>,
    /// Groups of linearly dependent variables (indices).
    pub dependent_groups: Vec<Vec<usize>>,
    /// Variables to keep so that the rest has full rank.
    pub recommended: Vec<usize>,
    /// Pairs of recommended variables whose estimates would correlate beyond
    /// `STRONG_CORRELATION`: `(a, b, rho)`, strongest first.
    pub correlated: Vec<(usize, usize, f64)>,
}

/// The pairs of `0..dim` whose `corr(a, b)` is at least `STRONG_CORRELATION` in magnitude,
/// strongest first.
pub fn strong_pairs(dim: usize, corr: impl Fn(usize, usize) -> f64) -> Vec<(usize, usize, f64)> {
    let mut out: Vec<(usize, usize, f64)> = (0..dim)
        .flat_map(|a| (a + 1..dim).map(move |b| (a, b)))
        .map(|(a, b)| (a, b, corr(a, b)))
        .filter(|(_, _, r)| r.abs() >= STRONG_CORRELATION)
        .collect();
    out.sort_by(|x, y| y.2.abs().total_cmp(&x.2.abs()));
    out
}

/// The correlations of the estimates of `keep` (full rank) from the normal matrix: the scaled
/// inverse `C_ab / sqrt(C_aa C_bb)`, as `strong_pairs` of the variables' indices.
fn correlated_among(
    jtj: &[f64],
    dim: usize,
    keep: &[usize],
    diag: &[f64],
) -> Vec<(usize, usize, f64)> {
    let k = keep.len();
    let m = DMatrix::from_fn(k, k, |a, c| {
        let (i, j) = (keep[a], keep[c]);
        jtj[i * dim + j] / (diag[i] * diag[j])
    });
    let Some(inv) = m.cholesky().map(|ch| ch.inverse()) else {
        return Vec::new();
    };
    strong_pairs(k, |a, b| inv[(a, b)] / (inv[(a, a)] * inv[(b, b)]).sqrt())
        .into_iter()
        .map(|(a, b, r)| (keep[a], keep[b], r))
        .collect()
}

/// `protect[k]` marks variables never proposed for removal (the encoder);
/// `prefer_keep[k]` marks variables removed only when nothing else in the group can be (tool).
pub fn analyze(jtj: &[f64], dim: usize, protect: &[bool], prefer_keep: &[bool]) -> Identifiability {
    let diag: Vec<f64> = (0..dim).map(|k| jtj[k * dim + k].max(0.0).sqrt()).collect();
    let dmax = diag.iter().cloned().fold(0.0, f64::max);
    let unidentifiable: Vec<usize> = (0..dim)
        .filter(|&k| diag[k] <= 1e-10 * dmax.max(1e-300))
        .collect();
    let mut keep: Vec<usize> = (0..dim).filter(|k| !unidentifiable.contains(k)).collect();
    let full = spectrum(jtj, dim, &keep, &diag);
    let singular_values = full.0.clone();
    let rank = singular_values
        .iter()
        .filter(|s| **s > RANK_TOL * singular_values.first().copied().unwrap_or(0.0))
        .count();
    let condition_number = match (singular_values.first(), singular_values.last()) {
        (Some(a), Some(b)) if *b > RANK_TOL * a => a / b,
        (Some(_), Some(_)) => f64::INFINITY,
        _ => f64::INFINITY,
    };
    // Add columns one at a time, protected ones first, then preferred ones, then the rest:
    // a column that does not raise the rank depends on those already kept, and the null
    // vector of the kept set plus that column (unique, as the kept set has full rank) names
    // exactly the parameters it depends on.
    let mut order: Vec<usize> = keep.iter().copied().filter(|&k| protect[k]).collect();
    order.extend(
        keep.iter()
            .copied()
            .filter(|&k| !protect[k] && prefer_keep[k]),
    );
    order.extend(
        keep.iter()
            .copied()
            .filter(|&k| !protect[k] && !prefer_keep[k]),
    );
    let mut kept: Vec<usize> = Vec::with_capacity(keep.len());
    let mut dependent_groups = Vec::new();
    for j in order {
        kept.push(j);
        if protect[j] || full_rank(jtj, dim, &kept, &diag) {
            continue;
        }
        let (sv, vecs) = spectrum(jtj, dim, &kept, &diag);
        let (smax, smin) = (sv[0], sv[sv.len() - 1]);
        if smin > RANK_TOL * smax || protect[j] {
            continue;
        }
        let null = vecs.column(sv.len() - 1);
        let mut group: Vec<usize> = (0..kept.len())
            .filter(|&a| null[a].abs() > GROUP_WEIGHT)
            .map(|a| kept[a])
            .collect();
        group.sort_unstable();
        dependent_groups.push(group);
        kept.pop();
    }
    keep = kept;
    keep.sort_unstable();
    let correlated = correlated_among(jtj, dim, &keep, &diag);
    Identifiability {
        rank,
        condition_number,
        singular_values,
        unidentifiable,
        dependent_groups,
        recommended: keep,
        correlated,
    }
}

/// The pivot order of a column-pivoted QR of the column-scaled Jacobian over `cols`, pivoting on
/// what each column explains of the residual: `forced` columns (the encoder or device frame)
/// are taken first; then, at each step, the column whose part orthogonal to those taken reduces
/// the linearised cost most (`g_b'^2 / |J_b'|^2`, computed from a pivoted Cholesky factor of
/// the scaled normal matrix). A column adding less than the rank tolerance is never taken, so
/// every prefix of the order has full rank. Returns the order of `cols` (without `forced`).
pub fn pivot_order(
    jtj: &[f64],
    jtr: &[f64],
    dim: usize,
    forced: &[usize],
    cols: &[usize],
) -> Vec<usize> {
    let all: Vec<usize> = forced.iter().chain(cols).copied().collect();
    let k = all.len();
    let diag: Vec<f64> = all
        .iter()
        .map(|&i| jtj[i * dim + i].max(0.0).sqrt())
        .collect();
    let h = |a: usize, c: usize| jtj[all[a] * dim + all[c]] / (diag[a] * diag[c]);
    let g = |a: usize| jtr[all[a]] / diag[a];
    let mut rest: Vec<f64> = (0..k)
        .map(|a| if diag[a] > 0.0 { 1.0 } else { 0.0 })
        .collect();
    let mut gres: Vec<f64> = (0..k)
        .map(|a| if diag[a] > 0.0 { g(a) } else { 0.0 })
        .collect();
    let mut factor: Vec<Vec<f64>> = Vec::new();
    let mut taken = vec![false; k];
    let mut order = Vec::new();
    let tol = 1e2 * RANK_TOL * RANK_TOL;
    for step in 0..k {
        let pick = if step < forced.len() {
            Some(step).filter(|&a| rest[a] > tol)
        } else {
            (forced.len()..k)
                .filter(|&b| !taken[b] && rest[b] > tol)
                .max_by(|&a, &b| {
                    (gres[a] * gres[a] / rest[a]).total_cmp(&(gres[b] * gres[b] / rest[b]))
                })
        };
        let Some(best) = pick else {
            if step < forced.len() {
                continue;
            }
            break;
        };
        let piv = rest[best].sqrt();
        let mut col = vec![0.0; k];
        for b in 0..k {
            if taken[b] || b == best || diag[b] == 0.0 {
                continue;
            }
            let mut v = h(b, best);
            for f in &factor {
                v -= f[b] * f[best];
            }
            col[b] = v / piv;
        }
        col[best] = piv;
        let z = gres[best] / piv;
        for b in 0..k {
            if !taken[b] && b != best {
                rest[b] -= col[b] * col[b];
                gres[b] -= col[b] * z;
            }
        }
        taken[best] = true;
        factor.push(col);
        if step >= forced.len() {
            order.push(all[best]);
        }
    }
    order
}

/// A cheap first test: the scaled submatrix has a Cholesky factor whose pivots all exceed
/// the rank tolerance (squared, as pivots are on the normal matrix's scale).
fn full_rank(jtj: &[f64], dim: usize, keep: &[usize], diag: &[f64]) -> bool {
    let k = keep.len();
    let m = DMatrix::from_fn(k, k, |a, c| {
        let (i, j) = (keep[a], keep[c]);
        jtj[i * dim + j] / (diag[i] * diag[j])
    });
    match m.cholesky() {
        Some(ch) => {
            let l = ch.l_dirty();
            (0..k).all(|a| l[(a, a)] * l[(a, a)] > 1e2 * RANK_TOL * RANK_TOL)
        }
        None => false,
    }
}

/// Singular values (descending) and the eigenvectors of the scaled normal matrix over `keep`.
fn spectrum(jtj: &[f64], dim: usize, keep: &[usize], diag: &[f64]) -> (Vec<f64>, DMatrix<f64>) {
    let k = keep.len();
    if k == 0 {
        return (Vec::new(), DMatrix::zeros(0, 0));
    }
    let m = DMatrix::from_fn(k, k, |a, c| {
        let (i, j) = (keep[a], keep[c]);
        jtj[i * dim + j] / (diag[i] * diag[j])
    });
    let eig = SymmetricEigen::new(m);
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let sv = order
        .iter()
        .map(|&i| eig.eigenvalues[i].max(0.0).sqrt())
        .collect();
    let vecs = DMatrix::from_fn(k, k, |r, c| eig.eigenvectors[(r, order[c])]);
    (sv, vecs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_zero_columns_and_a_duplicated_column() {
        // Columns: c0, c1 = c0 duplicated (dependent), c2 independent, c3 zero.
        let cols = [
            [1.0, 2.0, 0.5],
            [1.0, 2.0, 0.5],
            [0.0, 1.0, -1.0],
            [0.0, 0.0, 0.0],
        ];
        let mut jtj = vec![0.0; 16];
        for a in 0..4 {
            for c in 0..4 {
                jtj[a * 4 + c] = (0..3).map(|r| cols[a][r] * cols[c][r]).sum();
            }
        }
        let r = analyze(&jtj, 4, &[false; 4], &[false, true, false, false]);
        assert_eq!(r.unidentifiable, vec![3]);
        assert_eq!(r.dependent_groups, vec![vec![0, 1]]);
        assert_eq!(r.recommended, vec![1, 2]);
        assert_eq!(r.rank, 2);
        assert!(r.condition_number.is_infinite());
        // Pivoting takes the largest scaled column first; the duplicate adds nothing.
        // A residual along c2 only: c2 explains it all and comes first; the duplicate of c0
        // adds no rank and the zero column nothing.
        let r = [0.0, 1.0, -1.0];
        let jtr: Vec<f64> = (0..4)
            .map(|a| (0..3).map(|i| cols[a][i] * r[i]).sum())
            .collect();
        let order = pivot_order(&jtj, &jtr, 4, &[], &[0, 1, 2, 3]);
        assert_eq!(order.len(), 2);
        assert_eq!(order[0], 2);
        assert!(order.contains(&0) ^ order.contains(&1));
    }
}

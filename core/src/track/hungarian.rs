//! Minimum-cost assignment of rows to columns (Kuhn–Munkres with potentials, O(n²m)),
//! for real costs and at least as many columns as rows, with a gate: a row whose every
//! admissible column costs more than the gate stays unassigned. Written here because
//! the crates at hand take integer costs only.

/// The assignment of each row to a column (None: unassigned) minimising the total cost
/// `cost(row, col)`, where an assignment costing more than `gate` is replaced by
/// leaving the row unassigned at cost `gate`. Non-finite costs are never assigned.
pub fn assign(
    rows: usize,
    cols: usize,
    cost: impl Fn(usize, usize) -> f64,
    gate: f64,
) -> Vec<Option<usize>> {
    if rows == 0 {
        return Vec::new();
    }
    // Columns 0..cols are real; cols..cols+rows are one "unassigned" column per row.
    let m = cols + rows;
    let c = |i: usize, j: usize| -> f64 {
        if j < cols {
            let v = cost(i, j);
            if v.is_finite() && v <= gate {
                v
            } else {
                f64::INFINITY
            }
        } else if j - cols == i {
            gate
        } else {
            f64::INFINITY
        }
    };
    // e-maxx formulation, 1-based with a virtual column 0.
    let (mut u, mut v) = (vec![0.0; rows + 1], vec![0.0; m + 1]);
    let mut p = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=rows {
        p[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=m {
                if !used[j] {
                    let cur = c(i0 - 1, j - 1) - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            if !delta.is_finite() {
                // Cannot happen: every row has its own finite "unassigned" column.
                break;
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; rows];
    for j in 1..=cols {
        if p[j] != 0 {
            out[p[j] - 1] = Some(j - 1);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The cheapest assignment by trying every one (small problems).
    fn brute_force(rows: usize, cols: usize, cost: &[f64], gate: f64) -> f64 {
        fn go(
            i: usize,
            rows: usize,
            cols: usize,
            cost: &[f64],
            gate: f64,
            used: &mut Vec<bool>,
        ) -> f64 {
            if i == rows {
                return 0.0;
            }
            let mut best = gate + go(i + 1, rows, cols, cost, gate, used);
            for j in 0..cols {
                let c = cost[i * cols + j];
                if !used[j] && c <= gate {
                    used[j] = true;
                    best = best.min(c + go(i + 1, rows, cols, cost, gate, used));
                    used[j] = false;
                }
            }
            best
        }
        go(0, rows, cols, cost, gate, &mut vec![false; cols])
    }

    #[test]
    fn matches_brute_force_on_random_gated_problems() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for trial in 0..300 {
            let rows = rng.random_range(1..=5);
            let cols = rng.random_range(rows..=7);
            let cost: Vec<f64> = (0..rows * cols)
                .map(|_| rng.random::<f64>() * 10.0)
                .collect();
            let gate = if trial % 3 == 0 {
                100.0
            } else {
                rng.random::<f64>() * 8.0
            };
            let a = assign(rows, cols, |i, j| cost[i * cols + j], gate);
            let mut seen = vec![false; cols];
            let mut total = 0.0;
            for (i, col) in a.iter().enumerate() {
                match col {
                    Some(j) => {
                        assert!(!seen[*j], "column {j} assigned twice");
                        seen[*j] = true;
                        assert!(cost[i * cols + j] <= gate);
                        total += cost[i * cols + j];
                    }
                    None => total += gate,
                }
            }
            let best = brute_force(rows, cols, &cost, gate);
            assert!(
                (total - best).abs() < 1e-9,
                "trial {trial}: {total} vs {best}"
            );
        }
    }

    #[test]
    fn more_candidates_than_points_and_forbidden_pairs() {
        // Two points, three candidates; the nearest candidate of point 0 is forbidden.
        let cost = [f64::NAN, 1.0, 5.0, 0.5, 0.4, 9.0];
        let a = assign(2, 3, |i, j| cost[i * 3 + j], 6.0);
        assert_eq!(a, vec![Some(1), Some(0)]);
        assert_eq!(assign(0, 3, |_, _| 0.0, 1.0), vec![]);
        assert_eq!(assign(1, 0, |_, _| 0.0, 1.0), vec![None]);
    }
}

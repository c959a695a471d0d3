//! Linear assignment (minimum-cost bipartite matching) on dense `f64` cost matrices.
//!
//! # Algorithm
//! Shortest augmenting paths in the Jonker–Volgenant style (the formulation of Crouse,
//! "On implementing 2D rectangular assignment algorithms", 2016, also used by SciPy's
//! `linear_sum_assignment`), without JV's initialisation heuristics. Rows are inserted one
//! at a time. For each new row a Dijkstra search over the reduced costs
//! `c[i][j] - u[i] - v[j]` (dual potentials `u` per row, `v` per column) finds the cheapest
//! alternating path to a free column; the path is flipped and the potentials are shifted so
//! that reduced costs stay non-negative on every inserted row. After `k` insertions the
//! matching of the first `k` rows is optimal, so after the last one it is optimal. If a
//! search reaches no column at finite distance, no assignment with a finite total exists
//! and [`AssignError::Infeasible`] is returned.
//!
//! Two implementation details keep the scan loop branch-light: a settled column is "parked"
//! by setting its potential to `-inf` for the rest of the search (every later distance
//! there is `+inf`, so no settled flag is tested), and predecessors are not recorded
//! during the scan but recomputed for the few columns on the final path, with the very
//! same floating-point expression, so they are bitwise what the scan saw.
//!
//! # Shapes
//! With `rows <= cols` every row gets a distinct column. With `rows > cols` the transpose is
//! solved, so every column gets a distinct row and `rows - cols` rows are left `None`.
//! A matrix with no rows (or no columns) gives an empty assignment of cost 0.
//!
//! # Input rules
//! `f64::INFINITY` marks a forbidden pair. NaN and `-inf` are rejected with the position of
//! the first such entry in row-major order. Finite costs should stay far below `f64::MAX`
//! in magnitude (differences of costs and potentials must not overflow).
//!
//! # Determinism and tie rule
//! The result is a pure function of the bits of the input: only IEEE-754 additions,
//! subtractions and comparisons in a fixed order, no hashing, no threads, no fast-math, so
//! processes on any target with IEEE double arithmetic (SSE2 or better; not x87-only i586)
//! agree bit for bit. Ties
//! are broken as follows (rows and columns are those of the solved orientation, i.e. of the
//! transpose when `rows > cols`):
//! 1. rows are inserted in increasing index order;
//! 2. at each Dijkstra step the column with the smallest tentative distance is settled next;
//!    among equal distances an unassigned column beats an assigned one (it ends the search),
//!    and then the **lowest column index wins**;
//! 3. a column's predecessor on the path is the first scanned row that attains its final
//!    distance (a later row must be strictly shorter to take over).
//!
//! The reported cost is the sum of the chosen entries taken in increasing row order.
//!
//! # Complexity
//! With `r = min(rows, cols)` and `c = max(rows, cols)`: O(r² c) time in the worst case
//! (O(n³) for square matrices), much less on typical inputs; O(r + c) work memory held by a
//! reusable [`Solver`], plus a transposed copy of the matrix when `rows > cols`. The search
//! loop does not allocate; only the returned [`Assignment`] is allocated per call.

use std::fmt;

const INF: f64 = f64::INFINITY;
const NONE: usize = usize::MAX;

/// Dense row-major cost matrix; entry `(r, c)` is `data[r * cols + c]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CostMatrix {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f64>,
}

impl CostMatrix {
    /// Builds a matrix, checking that `data.len() == rows * cols`.
    pub fn new(rows: usize, cols: usize, data: Vec<f64>) -> Result<Self, AssignError> {
        check_shape(rows, cols, data.len())?;
        Ok(Self { rows, cols, data })
    }

    /// Builds a matrix from rows; every row must be as long as the first.
    pub fn from_rows(rows: &[Vec<f64>]) -> Result<Self, AssignError> {
        let cols = rows.first().map_or(0, Vec::len);
        if let Some((row, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != cols) {
            return Err(AssignError::RaggedRow { row, expected: cols, found: r.len() });
        }
        let data = rows.concat();
        Ok(Self { rows: rows.len(), cols, data })
    }

    /// Entry `(row, col)`, or `None` when out of range.
    pub fn get(&self, row: usize, col: usize) -> Option<f64> {
        if row < self.rows && col < self.cols {
            self.data.get(row * self.cols + col).copied()
        } else {
            None
        }
    }
}

fn check_shape(rows: usize, cols: usize, len: usize) -> Result<(), AssignError> {
    match rows.checked_mul(cols) {
        Some(n) if n == len => Ok(()),
        _ => Err(AssignError::DimensionMismatch { rows, cols, len }),
    }
}

/// An optimal assignment.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// For each row, its column, or `None` for rows left over when `rows > cols`.
    pub row_to_col: Vec<Option<usize>>,
    /// Sum of the chosen entries, in increasing row order.
    pub cost: f64,
}

/// Everything that can go wrong building, parsing or solving.
#[derive(Debug, Clone, PartialEq)]
pub enum AssignError {
    /// `data.len()` is not `rows * cols`.
    DimensionMismatch { rows: usize, cols: usize, len: usize },
    /// Row `row` (0-based) has `found` entries where the first row has `expected`.
    RaggedRow { row: usize, expected: usize, found: usize },
    /// Entry `(row, col)` (0-based) is NaN or `-inf`.
    InvalidCost { row: usize, col: usize, value: f64 },
    /// No assignment with a finite total cost exists.
    Infeasible,
    /// CSV `line` (1-based), field `column` (1-based) holds `token`, which is not a finite
    /// number, `inf` or `Infinity`.
    Parse { line: usize, column: usize, token: String },
    /// CSV `line` (1-based) has `found` fields where the first data line has `expected`.
    RaggedLine { line: usize, expected: usize, found: usize },
}

impl fmt::Display for AssignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::DimensionMismatch { rows, cols, len } => {
                write!(f, "cost matrix is {rows}x{cols} but has {len} entries")
            }
            Self::RaggedRow { row, expected, found } => {
                write!(f, "row {row} has {found} entries, expected {expected}")
            }
            Self::InvalidCost { row, col, value } => {
                write!(f, "cost at row {row}, column {col} is {value} (NaN and -inf are not allowed)")
            }
            Self::Infeasible => write!(f, "no assignment with a finite total cost exists"),
            Self::Parse { line, column, token } => write!(
                f,
                "line {line}, column {column}: invalid cost {token:?} (expected a finite number, inf or Infinity)"
            ),
            Self::RaggedLine { line, expected, found } => {
                write!(f, "line {line} has {found} fields, expected {expected}")
            }
        }
    }
}

impl std::error::Error for AssignError {}

/// Reusable solver holding the work buffers; reuse it to avoid reallocating per call.
#[derive(Debug, Clone, Default)]
pub struct Solver {
    u: Vec<f64>,                     // row potentials
    col4row: Vec<usize>,             // column assigned to each row
    v: Vec<f64>,                     // column potentials
    dist: Vec<f64>,                  // tentative shortest-path distances of the current search
    row4col: Vec<usize>,             // row assigned to each column, or NONE
    settled: Vec<(usize, f64, f64)>, // settled columns of the current search, in order
    visited: Vec<(usize, f64)>,      // rows scanned in the current search, with the distance offset
    transposed: Vec<f64>,
}

fn reset<T: Clone>(buf: &mut Vec<T>, len: usize, value: T) {
    buf.clear();
    buf.resize(len, value);
}

impl Solver {
    /// Creates a solver with empty buffers (they grow on first use).
    pub fn new() -> Self {
        Self::default()
    }

    /// Solves the minimum-cost assignment for `m` (see the module docs for the rules).
    pub fn solve(&mut self, m: &CostMatrix) -> Result<Assignment, AssignError> {
        let (rows, cols) = (m.rows, m.cols);
        check_shape(rows, cols, m.data.len())?;
        if let Some((k, &value)) = m.data.iter().enumerate().find(|(_, &x)| x.is_nan() || x == f64::NEG_INFINITY) {
            return Err(AssignError::InvalidCost { row: k / cols, col: k % cols, value });
        }
        let mut row_to_col = vec![None; rows];
        if rows == 0 || cols == 0 {
            return Ok(Assignment { row_to_col, cost: 0.0 });
        }
        if rows <= cols {
            self.run(&m.data, rows, cols)?;
            for (r, &c) in self.col4row.iter().enumerate() {
                row_to_col[r] = Some(c);
            }
        } else {
            let mut t = std::mem::take(&mut self.transposed);
            t.clear();
            t.reserve(m.data.len());
            for c in 0..cols {
                t.extend(m.data.iter().skip(c).step_by(cols));
            }
            let result = self.run(&t, cols, rows);
            self.transposed = t;
            result?;
            for (c, &r) in self.col4row.iter().enumerate() {
                row_to_col[r] = Some(c);
            }
        }
        let cost = row_to_col
            .iter()
            .enumerate()
            .filter_map(|(r, c)| c.map(|c| m.data[r * cols + c]))
            .fold(0.0, |acc, x| acc + x);
        if !cost.is_finite() {
            return Err(AssignError::Infeasible);
        }
        Ok(Assignment { row_to_col, cost })
    }

    /// Assigns every row of the `nr x nc` matrix `cost` (`nr <= nc`) into `col4row`.
    fn run(&mut self, cost: &[f64], nr: usize, nc: usize) -> Result<(), AssignError> {
        reset(&mut self.u, nr, 0.0);
        reset(&mut self.col4row, nr, NONE);
        reset(&mut self.v, nc, 0.0);
        reset(&mut self.dist, nc, INF);
        reset(&mut self.row4col, nc, NONE);
        self.settled.clear();
        self.settled.reserve(nc);
        self.visited.clear();
        self.visited.reserve(nr);
        for cur in 0..nr {
            self.insert_row(cost, nc, cur)?;
        }
        Ok(())
    }

    /// One shortest augmenting path from row `cur`, then augmentation and dual update.
    fn insert_row(&mut self, cost: &[f64], nc: usize, cur: usize) -> Result<(), AssignError> {
        let Self { u, col4row, v, dist, row4col, settled, visited, .. } = self;
        dist.fill(INF);
        settled.clear();
        visited.clear();
        let (mut i, mut min_val) = (cur, 0.0);
        let sink = loop {
            visited.push((i, min_val));
            let row = &cost[i * nc..(i + 1) * nc];
            let ui = u[i];
            let (mut lowest, mut best, mut best_free) = (INF, NONE, false);
            let (vs, ds, rs) = (&v[..nc], &mut dist[..nc], &row4col[..nc]);
            for j in 0..nc {
                let r = min_val + row[j] - ui - vs[j];
                let d = if r < ds[j] { r } else { ds[j] };
                ds[j] = d;
                if d <= lowest && (d < lowest || (rs[j] == NONE && !best_free)) {
                    (lowest, best, best_free) = (d, j, rs[j] == NONE);
                }
            }
            if lowest == INF {
                return Err(AssignError::Infeasible); // buffers are reset by the next `run`
            }
            min_val = lowest;
            // Park the settled column: with v = -inf every later r there is +inf, so the
            // scan needs no "settled" test; v is restored once the search ends.
            settled.push((best, lowest, v[best]));
            (dist[best], v[best]) = (INF, f64::NEG_INFINITY);
            if best_free {
                break best;
            }
            i = row4col[best];
        };
        settled.iter().for_each(|&(j, _, vj)| v[j] = vj);
        // Flip the path: the predecessor of settled column settled[k] is the first of the
        // rows visited[..=k] (those that scanned it) giving its minimal distance.
        let mut j = sink;
        loop {
            let k = settled.iter().position(|s| s.0 == j).unwrap_or(0);
            let (mut pred, mut low) = (cur, INF);
            for &(i, mv) in &visited[..=k] {
                let r = mv + cost[i * nc + j] - u[i] - v[j];
                if r < low {
                    (pred, low) = (i, r);
                }
            }
            row4col[j] = pred;
            let prev = std::mem::replace(&mut col4row[pred], j);
            if pred == cur {
                break;
            }
            j = prev;
        }
        // Shift potentials along the search tree: settled[k] was matched to visited[k + 1].
        u[cur] += min_val;
        for (&(j, d, _), &(i, _)) in settled.iter().zip(visited.iter().skip(1)) {
            let delta = min_val - d;
            u[i] += delta;
            v[j] -= delta;
        }
        Ok(())
    }
}

/// Solves with a fresh [`Solver`]; prefer reusing a `Solver` in loops.
pub fn solve(m: &CostMatrix) -> Result<Assignment, AssignError> {
    Solver::new().solve(m)
}

/// Parses one row per line, comma-separated; blank lines are ignored and `inf` /
/// `Infinity` mark forbidden entries. Errors name the 1-based line and field.
pub fn parse_csv(text: &str) -> Result<CostMatrix, AssignError> {
    let (mut data, mut rows, mut width) = (Vec::new(), 0, None);
    for (idx, line) in text.lines().enumerate() {
        let (line, no) = (line.trim(), idx + 1);
        if line.is_empty() {
            continue;
        }
        let before = data.len();
        for (k, token) in line.split(',').map(str::trim).enumerate() {
            let bad = || AssignError::Parse { line: no, column: k + 1, token: token.to_string() };
            data.push(parse_cost(token).ok_or_else(bad)?);
        }
        let found = data.len() - before;
        match width {
            Some(expected) if expected != found => return Err(AssignError::RaggedLine { line: no, expected, found }),
            _ => width = Some(found),
        }
        rows += 1;
    }
    CostMatrix::new(rows, width.unwrap_or(0), data)
}

fn parse_cost(token: &str) -> Option<f64> {
    let x: f64 = token.parse().ok()?;
    let word = token.strip_prefix('+').unwrap_or(token).to_ascii_lowercase();
    // Rejects NaN, -inf, and finite-looking literals that overflow (such as 1e999).
    let spelled_inf = x == INF && (word == "inf" || word == "infinity");
    (x.is_finite() || spelled_inf).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    struct SplitMix(u64);
    impl SplitMix {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }
        fn unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
        fn permutation(&mut self, n: usize) -> Vec<usize> {
            let mut p: Vec<usize> = (0..n).collect();
            for k in (1..n).rev() {
                p.swap(k, self.below(k + 1));
            }
            p
        }
    }

    /// Mix of integer costs (many ties) and real costs, some negative, some forbidden.
    fn random_matrix(rng: &mut SplitMix, rows: usize, cols: usize, forbid: f64) -> CostMatrix {
        let integer = rng.next() & 1 == 0;
        let data = (0..rows * cols)
            .map(|_| match rng.unit() {
                p if p < forbid => INF,
                _ if integer => rng.below(21) as f64 - 5.0,
                _ => rng.unit() * 200.0 - 50.0,
            })
            .collect();
        CostMatrix::new(rows, cols, data).unwrap()
    }

    fn transpose(m: &CostMatrix) -> CostMatrix {
        let data = (0..m.rows * m.cols).map(|k| m.data[(k % m.rows) * m.cols + k / m.rows]);
        CostMatrix::new(m.cols, m.rows, data.collect()).unwrap()
    }

    /// Minimum over injective maps from the smaller side into the larger one.
    fn brute(m: &CostMatrix) -> Option<f64> {
        fn go(k: usize, n: usize, at: &dyn Fn(usize, usize) -> f64, used: &mut [bool], acc: f64) -> f64 {
            if k == n {
                return acc;
            }
            let mut best = INF;
            for l in 0..used.len() {
                if !used[l] && at(k, l).is_finite() {
                    used[l] = true;
                    best = best.min(go(k + 1, n, at, used, acc + at(k, l)));
                    used[l] = false;
                }
            }
            best
        }
        let wide = m.rows <= m.cols;
        let at = |s: usize, l: usize| {
            if wide {
                m.data[s * m.cols + l]
            } else {
                m.data[l * m.cols + s]
            }
        };
        let best = go(0, m.rows.min(m.cols), &at, &mut vec![false; m.rows.max(m.cols)], 0.0);
        best.is_finite().then_some(best)
    }

    /// Distinct columns, min(rows, cols) rows assigned, cost == sum of chosen entries.
    fn assert_valid(m: &CostMatrix, a: &Assignment) {
        assert_eq!(a.row_to_col.len(), m.rows);
        let mut seen = vec![false; m.cols];
        let mut sum = 0.0;
        for (r, c) in a.row_to_col.iter().enumerate() {
            if let Some(c) = *c {
                assert!(!seen[c], "column {c} assigned twice");
                seen[c] = true;
                sum += m.get(r, c).unwrap();
            }
        }
        assert_eq!(seen.iter().filter(|&&s| s).count(), m.rows.min(m.cols));
        assert_eq!(a.cost.to_bits(), sum.to_bits());
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
    }

    /// Textbook O(n^2 m) Hungarian (e-maxx formulation) on finite costs, rows <= cols: an
    /// independent reference for sizes brute force cannot reach.
    fn reference(m: &CostMatrix) -> f64 {
        let (n, k) = (m.rows, m.cols);
        let a = |i: usize, j: usize| m.data[(i - 1) * k + j - 1];
        let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; k + 1]);
        let (mut p, mut way) = (vec![0usize; k + 1], vec![0usize; k + 1]);
        for i in 1..=n {
            p[0] = i;
            let (mut j0, mut minv, mut used) = (0, vec![INF; k + 1], vec![false; k + 1]);
            while p[j0] != 0 {
                used[j0] = true;
                let (i0, mut delta, mut j1) = (p[j0], INF, 0);
                for j in (1..=k).filter(|&j| !used[j]) {
                    let cur = a(i0, j) - u[i0] - v[j];
                    if cur < minv[j] {
                        (minv[j], way[j]) = (cur, j0);
                    }
                    if minv[j] < delta {
                        (delta, j1) = (minv[j], j);
                    }
                }
                for j in 0..=k {
                    if used[j] {
                        u[p[j]] += delta;
                        v[j] -= delta;
                    } else {
                        minv[j] -= delta;
                    }
                }
                j0 = j1;
            }
            while j0 != 0 {
                p[j0] = p[way[j0]];
                j0 = way[j0];
            }
        }
        (1..=k).filter(|&j| p[j] != 0).map(|j| a(p[j], j)).sum()
    }

    fn check_against_brute(m: &CostMatrix) {
        match (solve(m), brute(m)) {
            (Ok(a), Some(b)) => {
                assert_valid(m, &a);
                assert!(close(a.cost, b), "solver {} vs brute {} for {m:?}", a.cost, b);
            }
            (Err(AssignError::Infeasible), None) => {}
            (got, want) => panic!("solver {got:?} vs brute {want:?} for {m:?}"),
        }
    }

    #[test]
    fn assignment_is_optimal_against_brute_force_up_to_eight() {
        let mut rng = SplitMix(1);
        for n in 1..=8 {
            for _ in 0..6 {
                check_against_brute(&random_matrix(&mut rng, n, n, 0.0));
            }
        }
    }

    #[test]
    fn rectangular_matrices_are_optimal_in_both_orientations() {
        let mut rng = SplitMix(2);
        for rows in 1..=7 {
            for cols in (1..=7).filter(|&c| c != rows) {
                for _ in 0..4 {
                    let m = random_matrix(&mut rng, rows, cols, 0.0);
                    check_against_brute(&m);
                    check_against_brute(&transpose(&m));
                }
            }
        }
    }

    #[test]
    fn forbidden_entries_are_avoided_and_feasibility_matches_brute_force() {
        let mut rng = SplitMix(3);
        for _ in 0..300 {
            let (rows, cols) = (1 + rng.below(6), 1 + rng.below(6));
            check_against_brute(&random_matrix(&mut rng, rows, cols, 0.4));
        }
        let m = CostMatrix::from_rows(&[vec![1.0, INF], vec![INF, 100.0]]).unwrap();
        assert_eq!(solve(&m).unwrap().row_to_col, vec![Some(0), Some(1)]);
    }

    #[test]
    fn infeasible_matrices_are_reported_as_errors() {
        let square = CostMatrix::from_rows(&[vec![1.0, INF], vec![2.0, INF]]).unwrap();
        assert_eq!(solve(&square), Err(AssignError::Infeasible));
        let tall = CostMatrix::from_rows(&[vec![1.0, INF], vec![2.0, INF], vec![3.0, INF]]).unwrap();
        assert_eq!(solve(&tall), Err(AssignError::Infeasible));
        let all = CostMatrix::new(3, 3, vec![INF; 9]).unwrap();
        assert_eq!(Solver::new().solve(&all), Err(AssignError::Infeasible));
        let overflow = CostMatrix::from_rows(&[vec![f64::MAX, INF], vec![INF, f64::MAX]]).unwrap();
        assert_eq!(solve(&overflow), Err(AssignError::Infeasible));
    }

    #[test]
    fn all_equal_matrix_gives_identity_and_identical_output_on_repeated_calls() {
        let m = CostMatrix::new(40, 40, vec![1.5; 1600]).unwrap();
        let mut solver = Solver::new();
        let first = solver.solve(&m).unwrap();
        assert_valid(&m, &first);
        assert_eq!(first.row_to_col, (0..40).map(Some).collect::<Vec<_>>());
        for _ in 0..3 {
            assert_eq!(solver.solve(&m).unwrap(), first);
            assert_eq!(solve(&m).unwrap(), first);
        }
    }

    #[test]
    fn ties_go_to_a_free_column_first_then_the_lowest_column_index() {
        let wide = CostMatrix::from_rows(&[vec![2.0, 1.0, 1.0, 1.0]]).unwrap();
        assert_eq!(solve(&wide).unwrap().row_to_col, vec![Some(1)]);
        let tall = CostMatrix::from_rows(&[vec![5.0], vec![5.0], vec![5.0]]).unwrap();
        assert_eq!(solve(&tall).unwrap().row_to_col, vec![Some(0), None, None]);
        let m = CostMatrix::from_rows(&[vec![0.0, 0.0, 9.0], vec![0.0, 0.0, 9.0]]).unwrap();
        assert_eq!(solve(&m).unwrap().row_to_col, vec![Some(0), Some(1)]);
    }

    #[test]
    fn reused_solver_agrees_bitwise_with_fresh_solvers_across_shapes() {
        let mut rng = SplitMix(4);
        let mut solver = Solver::new();
        for _ in 0..50 {
            let (rows, cols) = (1 + rng.below(30), 1 + rng.below(30));
            let m = random_matrix(&mut rng, rows, cols, 0.1);
            let (a, b) = (solver.solve(&m), solve(&m));
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
    }

    #[test]
    fn nan_and_negative_infinity_are_rejected_with_their_position() {
        let m = CostMatrix::from_rows(&[vec![1.0, 2.0], vec![3.0, f64::NAN]]).unwrap();
        assert!(matches!(solve(&m), Err(AssignError::InvalidCost { row: 1, col: 1, value }) if value.is_nan()));
        let m = CostMatrix::from_rows(&[vec![1.0, f64::NEG_INFINITY, 0.0]]).unwrap();
        let err = solve(&m).unwrap_err();
        assert!(matches!(err, AssignError::InvalidCost { row: 0, col: 1, .. }));
        assert!(err.to_string().contains("row 0, column 1"));
    }

    #[test]
    fn empty_and_zero_width_matrices_give_zero_cost() {
        let a = solve(&CostMatrix::new(0, 0, vec![]).unwrap()).unwrap();
        assert_eq!((a.row_to_col.len(), a.cost), (0, 0.0));
        let a = solve(&CostMatrix::new(3, 0, vec![]).unwrap()).unwrap();
        assert_eq!((a.row_to_col, a.cost), (vec![None; 3], 0.0));
        assert_eq!(parse_csv("\n \n").unwrap(), CostMatrix::new(0, 0, vec![]).unwrap());
    }

    #[test]
    fn matrix_constructors_check_their_shape() {
        let err = CostMatrix::new(2, 3, vec![0.0; 5]).unwrap_err();
        assert_eq!(err, AssignError::DimensionMismatch { rows: 2, cols: 3, len: 5 });
        let err = CostMatrix::from_rows(&[vec![1.0, 2.0], vec![3.0, 4.0], vec![5.0]]).unwrap_err();
        assert_eq!(err, AssignError::RaggedRow { row: 2, expected: 2, found: 1 });
        assert!(err.to_string().contains("row 2"));
        let m = CostMatrix::from_rows(&[vec![1.0, 2.0], vec![3.0, 4.0]]).unwrap();
        assert_eq!((m.get(1, 0), m.get(2, 0), m.get(0, 2)), (Some(3.0), None, None));
        let broken = CostMatrix { rows: 2, cols: 2, data: vec![1.0] };
        assert!(matches!(solve(&broken), Err(AssignError::DimensionMismatch { .. })));
    }

    #[test]
    fn csv_is_parsed_with_blank_lines_and_infinity() {
        let m = parse_csv("1, 2.5 ,inf\r\n\n  \n-3,Infinity,4e1\n+INF,0,-0.5\n").unwrap();
        assert_eq!((m.rows, m.cols), (3, 3));
        assert_eq!(m.data, vec![1.0, 2.5, INF, -3.0, INF, 40.0, INF, 0.0, -0.5]);
        assert_eq!(solve(&m).unwrap().row_to_col, vec![Some(1), Some(0), Some(2)]);
    }

    #[test]
    fn csv_errors_name_line_column_and_token() {
        let parse = |line, column, token: &str| AssignError::Parse { line, column, token: token.into() };
        assert_eq!(parse_csv("1,2\n\n3,x4\n"), Err(parse(3, 2, "x4")));
        assert_eq!(parse_csv("nan,1"), Err(parse(1, 1, "nan")));
        assert_eq!(parse_csv("1,-inf"), Err(parse(1, 2, "-inf")));
        assert_eq!(parse_csv("1,,2"), Err(parse(1, 2, "")));
        assert_eq!(parse_csv("1e999"), Err(parse(1, 1, "1e999")));
        let ragged = parse_csv("1,2\n3,4\n\n5\n").unwrap_err();
        assert_eq!(ragged, AssignError::RaggedLine { line: 4, expected: 2, found: 1 });
        assert_eq!(
            parse_csv("1,2\n3,x4").unwrap_err().to_string(),
            "line 2, column 2: invalid cost \"x4\" (expected a finite number, inf or Infinity)"
        );
    }

    proptest! {
        #[test]
        fn small_random_matrices_match_brute_force_and_are_permutations(
            (n, data) in (1usize..=7).prop_flat_map(|n| (Just(n), prop::collection::vec(-100.0f64..100.0, n * n)))
        ) {
            let m = CostMatrix::new(n, n, data).unwrap();
            let a = solve(&m).unwrap();
            assert_valid(&m, &a);
            prop_assert!(close(a.cost, brute(&m).unwrap()));
        }

        #[test]
        fn medium_random_matrices_match_a_textbook_hungarian_in_both_orientations(
            rows in 1usize..=40, cols in 1usize..=40, seed: u64
        ) {
            let m = random_matrix(&mut SplitMix(seed), rows, cols, 0.0);
            let a = solve(&m).unwrap();
            assert_valid(&m, &a);
            let want = if rows <= cols { reference(&m) } else { reference(&transpose(&m)) };
            prop_assert!(close(a.cost, want), "solver {} vs reference {}", a.cost, want);
        }

        #[test]
        fn large_random_matrices_beat_identity_and_twenty_random_permutations(n in 1usize..=60, seed: u64) {
            let mut rng = SplitMix(seed);
            let m = random_matrix(&mut rng, n, n, 0.0);
            let a = solve(&m).unwrap();
            assert_valid(&m, &a);
            let total = |p: &[usize]| p.iter().enumerate().map(|(r, &c)| m.data[r * n + c]).sum::<f64>();
            let identity: Vec<usize> = (0..n).collect();
            prop_assert!(a.cost <= total(&identity) + 1e-9 * (1.0 + a.cost.abs()));
            for _ in 0..20 {
                let p = rng.permutation(n);
                prop_assert!(a.cost <= total(&p) + 1e-9 * (1.0 + a.cost.abs()));
            }
        }
    }
}

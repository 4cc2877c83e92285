//! Sparse linear algebra of the KKT system: a compressed-column pattern
//! built once per topology, with a slot lookup so that assembly writes
//! straight into the value array, and a sparse LU (faer, partial pivoting,
//! COLAMD column order) whose symbolic analysis is done once per pattern and
//! reused by every Newton step.
//!
//! The KKT matrix is symmetric indefinite (saddle point: zero diagonal on the
//! multiplier rows), hence no Cholesky: the chains are factored as L D Lᵀ
//! without pivoting (their diagonal blocks are Hessians plus the
//! pseudo-time metric), with pivoted band LU wherever a pivot is too small,
//! and the border by dense LU with pivoting; the inertia, asked for a
//! converged state's stability, comes from the same block elimination. Its graph is
//! three chains (the curves) joined at the triple-line node, bordered by the
//! two dense volume-constraint rows: the factor has O(N) fill.
//!
//! The default solver ([`KktSolver`]) eliminates by blocks: a band
//! factorisation per chain A_cc, then the Schur complement S = A_BB − Σ_c A_Bc A_cc⁻¹ A_cB of
//! the border (triple node, multipliers, auxiliary unknowns and, with
//! contact, the neighbours of the fourth chain that the nodes of pairs
//! within d̂ form), with A_Bc kept sparse and S factored densely (faer's
//! blocked LU from 32 border unknowns on).

use faer::Par;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::solvers::{PartialPivLu, SolveCore};
use faer::sparse::linalg::lu::{LuRef, NumericLu, SymbolicLu, factorize_symbolic_lu};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, MatRef};

/// Compressed sparse column pattern of a square matrix, rows sorted per column.
#[derive(Clone, Debug)]
pub struct Pattern {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
}

impl Pattern {
    /// Pattern holding the given (row, column) entries (duplicates merged)
    /// and the full diagonal.
    pub fn new(n: usize, entries: impl IntoIterator<Item = (usize, usize)>) -> Self {
        // A counting sort by column into one buffer (the diagonal first),
        // then each column sorted and deduplicated in place: a refresh of
        // the contact candidates rebuilds a pattern of ≈ 30k entries.
        let entries: Vec<(usize, usize)> = entries.into_iter().collect();
        let mut start = vec![1usize; n + 1];
        start[n] = 0;
        for &(i, j) in &entries {
            assert!(i < n && j < n, "pattern entry ({i}, {j}) outside {n}×{n}");
            start[j] += 1;
        }
        let mut total = 0;
        for c in start.iter_mut() {
            (*c, total) = (total, total + *c);
        }
        let mut next = start.clone();
        let mut rows = vec![0; total];
        for j in 0..n {
            rows[next[j]] = j;
            next[j] += 1;
        }
        for (i, j) in entries {
            rows[next[j]] = i;
            next[j] += 1;
        }
        let mut col_ptr = Vec::with_capacity(n + 1);
        col_ptr.push(0);
        let mut len = 0;
        // Duplicates dropped before the sort (a column holds each of its
        // ≈ 12 rows about twice).
        let mut seen = vec![usize::MAX; n];
        for j in 0..n {
            let col = &mut rows[start[j]..start[j + 1]];
            let mut kept = 0;
            for k in 0..col.len() {
                let i = col[k];
                if seen[i] != j {
                    seen[i] = j;
                    col[kept] = i;
                    kept += 1;
                }
            }
            col[..kept].sort_unstable();
            rows.copy_within(start[j]..start[j] + kept, len);
            len += kept;
            col_ptr.push(len);
        }
        rows.truncate(len);
        Self { n, col_ptr, row_idx: rows }
    }

    /// Matrix dimension.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Rows of the entries in column `col`.
    pub fn column(&self, col: usize) -> &[usize] {
        &self.row_idx[self.col_ptr[col]..self.col_ptr[col + 1]]
    }

    /// Rows and slots of the entries in column `col`.
    fn column_slots(&self, col: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        (self.col_ptr[col]..self.col_ptr[col + 1]).map(move |k| (self.row_idx[k], k))
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.row_idx.len()
    }

    /// Position of entry (row, col) in the value array; panics if absent
    /// (a missing entry is an assembly bug, not a runtime condition).
    pub fn slot(&self, row: usize, col: usize) -> usize {
        let range = self.col_ptr[col]..self.col_ptr[col + 1];
        match self.row_idx[range.clone()].binary_search(&row) {
            Ok(k) => range.start + k,
            Err(_) => panic!("entry ({row}, {col}) is not in the pattern"),
        }
    }

    /// The same pattern with one extra dense last row and column (for
    /// bordered systems such as pseudo-arclength continuation), and the map
    /// from old slots to new ones.
    pub fn bordered(&self) -> (Pattern, Vec<usize>) {
        let n = self.n;
        let mut col_ptr = Vec::with_capacity(n + 2);
        let mut row_idx = Vec::with_capacity(self.nnz() + 2 * n + 1);
        let mut map = Vec::with_capacity(self.nnz());
        col_ptr.push(0);
        for j in 0..n {
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                map.push(row_idx.len());
                row_idx.push(self.row_idx[k]);
            }
            row_idx.push(n);
            col_ptr.push(row_idx.len());
        }
        row_idx.extend(0..=n);
        col_ptr.push(row_idx.len());
        (Pattern { n: n + 1, col_ptr, row_idx }, map)
    }

    /// y += A x for values `vals` in this pattern.
    pub fn mul_add(&self, vals: &[f64], x: &[f64], y: &mut [f64]) {
        for j in 0..self.n {
            for k in self.col_ptr[j]..self.col_ptr[j + 1] {
                y[self.row_idx[k]] += vals[k] * x[j];
            }
        }
    }

    /// Iterator over (row, col, slot).
    pub fn entries(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        (0..self.n).flat_map(move |j| (self.col_ptr[j]..self.col_ptr[j + 1]).map(move |k| (self.row_idx[k], j, k)))
    }
}

/// A pattern by rows, for the residual b − A x of [`KktSolver::solve`]'s
/// backward-error check: each row is summed in ascending column order from
/// 0, the same bits as [`Pattern::mul_add`]'s accumulation by columns, from
/// a copy of the values in row order (made beside the factorisation). On
/// one thread: split between two, the rows written by the helper cost more
/// to read back than the split saved (8.5 against 7 µs at N = 200).
#[derive(Clone, Debug)]
struct Rows {
    row_ptr: Vec<usize>,
    col: Vec<usize>,
    /// Slot in the pattern's value array of each entry, by rows.
    slot: Vec<usize>,
}

impl Rows {
    fn new(pattern: &Pattern) -> Self {
        let n = pattern.dim();
        let mut row_ptr = vec![0; n + 1];
        for &i in &pattern.row_idx {
            row_ptr[i + 1] += 1;
        }
        for i in 0..n {
            row_ptr[i + 1] += row_ptr[i];
        }
        let mut next = row_ptr[..n].to_vec();
        let (mut col, mut slot) = (vec![0; pattern.nnz()], vec![0; pattern.nnz()]);
        // Columns in ascending order: each row's entries come out sorted.
        for j in 0..n {
            for (i, k) in pattern.column_slots(j) {
                col[next[i]] = j;
                slot[next[i]] = k;
                next[i] += 1;
            }
        }
        Self { row_ptr, col, slot }
    }

    /// The values `vals` (in the pattern's slots) in row order into
    /// `by_rows`, and each row's Σ |a_ij| into `sums` (in ascending column
    /// order from 0, the bits of an accumulation by columns).
    fn gather(&self, vals: &[f64], by_rows: &mut [f64], sums: &mut [f64]) {
        for (i, sum) in sums.iter_mut().enumerate() {
            let (lo, hi) = (self.row_ptr[i], self.row_ptr[i + 1]);
            *sum = by_rows[lo..hi].iter_mut().zip(&self.slot[lo..hi]).fold(0.0, |s, (out, &k)| {
                *out = vals[k];
                s + out.abs()
            });
        }
    }

    /// r = b − A x for the values `by_rows` of the entries in row order.
    fn residual(&self, by_rows: &[f64], b: &[f64], x: &[f64], r: &mut [f64]) {
        for (i, ri) in r.iter_mut().enumerate() {
            let (lo, hi) = (self.row_ptr[i], self.row_ptr[i + 1]);
            let ax = by_rows[lo..hi].iter().zip(&self.col[lo..hi]).fold(0.0, |s, (a, &j)| s + a * x[j]);
            *ri = b[i] - ax;
        }
    }
}

/// Error of a sparse factorisation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinearError {
    /// No pivot could be found: the KKT matrix is singular.
    #[error("singular KKT matrix (no pivot at elimination step {0})")]
    Singular(usize),
    /// Allocation or other backend failure.
    #[error("sparse factorisation failed: {0}")]
    Backend(String),
}

/// Sparse LU with a reusable symbolic analysis, on the row-equilibrated
/// matrix (each row scaled to unit max-norm): the KKT rows of auxiliary
/// unknowns carry entries as large as the stiffest node rows, and without
/// equilibration partial pivoting picks them and fills the factor.
pub struct SparseLu {
    symbolic_mat: SymbolicSparseColMat<usize>,
    symbolic: SymbolicLu<usize>,
    numeric: NumericLu<usize, f64>,
    factor_buf: MemBuffer,
    solve_buf: MemBuffer,
    factored: bool,
    row_idx: Vec<usize>,
    row_scale: Vec<f64>,
    scaled: Vec<f64>,
}

impl SparseLu {
    /// Symbolic analysis of `pattern` (column ordering, elimination structure).
    pub fn new(pattern: &Pattern) -> Result<Self, LinearError> {
        let symbolic_mat = SymbolicSparseColMat::new_checked(
            pattern.n,
            pattern.n,
            pattern.col_ptr.clone(),
            None,
            pattern.row_idx.clone(),
        );
        let symbolic = factorize_symbolic_lu(symbolic_mat.as_ref(), Default::default())
            .map_err(|e| LinearError::Backend(format!("{e:?}")))?;
        let factor_buf = MemBuffer::new(symbolic.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()));
        let solve_buf = MemBuffer::new(symbolic.solve_in_place_scratch::<f64>(1, Par::Seq));
        Ok(Self {
            symbolic_mat,
            symbolic,
            numeric: NumericLu::new(),
            factor_buf,
            solve_buf,
            factored: false,
            row_idx: pattern.row_idx.clone(),
            row_scale: vec![1.0; pattern.n],
            scaled: vec![0.0; pattern.nnz()],
        })
    }

    /// Numeric factorisation of the matrix with values `vals` in the pattern.
    pub fn factor(&mut self, vals: &[f64]) -> Result<(), LinearError> {
        self.factored = false;
        if vals.iter().any(|v| !v.is_finite()) {
            return Err(LinearError::Backend("non-finite matrix entry".into()));
        }
        self.row_scale.fill(0.0);
        for (&i, v) in self.row_idx.iter().zip(vals) {
            self.row_scale[i] = self.row_scale[i].max(v.abs());
        }
        for s in &mut self.row_scale {
            *s = if *s > 0.0 { 1.0 / *s } else { 1.0 };
        }
        for ((out, &i), v) in self.scaled.iter_mut().zip(&self.row_idx).zip(vals) {
            *out = v * self.row_scale[i];
        }
        let mat = SparseColMatRef::new(self.symbolic_mat.as_ref(), &self.scaled);
        self.symbolic
            .factorize_numeric_lu(
                &mut self.numeric,
                mat,
                Par::Seq,
                MemStack::new(&mut self.factor_buf),
                Default::default(),
            )
            .map_err(|e| match e {
                faer::sparse::linalg::LuError::SymbolicSingular { index } => LinearError::Singular(index),
                other => LinearError::Backend(format!("{other:?}")),
            })?;
        self.factored = true;
        Ok(())
    }

    /// Solve A x = rhs in place with the last factorisation. A non-finite
    /// result (a zero pivot) is reported as singular.
    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        assert!(self.factored, "solve before a successful factorisation");
        let n = rhs.len();
        for (r, s) in rhs.iter_mut().zip(&self.row_scale) {
            *r *= s;
        }
        let lu = LuRef::new_unchecked(&self.symbolic, &self.numeric);
        let mat = MatMut::from_column_major_slice_mut(rhs, n, 1);
        lu.solve_in_place_with_conj(Conj::No, mat, Par::Seq, MemStack::new(&mut self.solve_buf));
        if rhs.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(LinearError::Singular(n)) }
    }
}

/// Block structure of a KKT matrix: independent chains of unknowns (the
/// curves), each banded with half-bandwidth `bandwidth` in its own order, and
/// a dense border (triple-line node, auxiliary unknowns, multipliers, the
/// continuation parameter, nodes in contact) coupled to all of them. Every
/// index belongs to exactly one chain or to the border.
#[derive(Clone, Debug, PartialEq)]
pub struct Structure {
    /// Global indices of each chain, in band order.
    pub chains: Vec<Vec<usize>>,
    /// Global indices of the border.
    pub border: Vec<usize>,
    /// Half-bandwidth of each chain block.
    pub bandwidths: Vec<usize>,
    /// Entries that do not fit the chains are optional couplings (contact
    /// pairs, most of them beyond d̂ and exactly zero): the solver takes the
    /// unknowns of the nonzero ones into a chain of their own at each
    /// factorisation and skips the zero ones (see [`KktSolver`]).
    pub adaptive: bool,
}

impl Structure {
    /// Chains from contiguous index ranges, everything else the border.
    pub fn from_ranges(n: usize, ranges: &[std::ops::Range<usize>], bandwidth: usize) -> Self {
        let chains: Vec<Vec<usize>> = ranges.iter().map(|r| r.clone().collect()).collect();
        let mut in_chain = vec![false; n];
        chains.iter().flatten().for_each(|&i| in_chain[i] = true);
        let bandwidths = vec![bandwidth; chains.len()];
        Self { chains, border: (0..n).filter(|&i| !in_chain[i]).collect(), bandwidths, adaptive: false }
    }

    /// The same structure with `indices` moved from their chains to the border.
    pub fn with_border(&self, indices: &[usize]) -> Self {
        let n = self.chains.iter().flatten().chain(&self.border).map(|&i| i + 1).max().unwrap_or(0);
        let mut moved = vec![false; n];
        let mut is_chain = vec![false; n];
        self.chains.iter().flatten().for_each(|&i| is_chain[i] = true);
        for &i in indices {
            if i < n && is_chain[i] {
                moved[i] = true;
            }
        }
        let chains = self.chains.iter().map(|c| c.iter().copied().filter(|&i| !moved[i]).collect()).collect();
        let mut border = self.border.clone();
        border.extend((0..n).filter(|&i| moved[i]));
        Self { chains, border, bandwidths: self.bandwidths.clone(), adaptive: self.adaptive }
    }

    /// The same structure with the chain indices `indices` taken out of
    /// their chains into a chain of their own, ordered by reverse
    /// Cuthill–McKee on `pattern`, and the indices of the old chains coupled
    /// to them moved to the border (chains must not couple). `None` when
    /// that chain's bandwidth exceeds `max_bandwidth` (the dense border is
    /// then cheaper).
    pub fn with_chain(&self, pattern: &Pattern, indices: &[usize], max_bandwidth: usize) -> Option<Self> {
        self.with_chain_ignoring(pattern, indices, max_bandwidth, &[])
    }

    /// [`Structure::with_chain`] on `pattern` without the slots flagged in
    /// `ignore` (all kept when it is empty).
    fn with_chain_ignoring(
        &self,
        pattern: &Pattern,
        indices: &[usize],
        max_bandwidth: usize,
        ignore: &[bool],
    ) -> Option<Self> {
        let n = pattern.dim();
        let mut is_chain = vec![false; n];
        self.chains.iter().flatten().for_each(|&i| is_chain[i] = true);
        let mut member = vec![false; n];
        indices.iter().filter(|&&i| is_chain[i]).for_each(|&i| member[i] = true);
        let nodes: Vec<usize> = (0..n).filter(|&i| member[i]).collect();
        let (order, bandwidth) = reverse_cuthill_mckee(pattern, &nodes, &member, ignore);
        if order.is_empty() || bandwidth > max_bandwidth {
            return None;
        }
        let kept = |k: usize| ignore.get(k).is_none_or(|&skip| !skip);
        let neighbours: Vec<usize> = nodes
            .iter()
            .flat_map(|&j| pattern.column_slots(j).filter(|&(_, k)| kept(k)).map(|(i, _)| i))
            .filter(|&i| is_chain[i] && !member[i])
            .collect();
        let mut out = self.with_border(&neighbours);
        for c in &mut out.chains {
            c.retain(|&i| !member[i]);
        }
        out.chains.push(order);
        out.bandwidths.push(bandwidth);
        Some(out)
    }
}

/// Reverse Cuthill–McKee order of `nodes` (flagged in `member`) on the graph
/// of `pattern` restricted to them (without the slots flagged in `ignore`),
/// each connected component started from a node of least degree, and the
/// half-bandwidth of that order.
fn reverse_cuthill_mckee(pattern: &Pattern, nodes: &[usize], member: &[bool], ignore: &[bool]) -> (Vec<usize>, usize) {
    let adjacent = |j: usize| {
        pattern.column_slots(j).filter(|&(i, k)| member[i] && ignore.get(k).is_none_or(|&skip| !skip)).map(|(i, _)| i)
    };
    let degree = |j: usize| adjacent(j).filter(|&i| i != j).count();
    let mut seen = vec![false; member.len()];
    let mut order = Vec::with_capacity(nodes.len());
    let mut starts: Vec<usize> = nodes.to_vec();
    starts.sort_by_key(|&j| degree(j));
    for &start in &starts {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        let mut head = order.len();
        order.push(start);
        while head < order.len() {
            let j = order[head];
            head += 1;
            let mut next: Vec<usize> = adjacent(j).filter(|&i| !seen[i]).collect();
            next.sort_by_key(|&i| degree(i));
            for i in next {
                seen[i] = true;
                order.push(i);
            }
        }
    }
    order.reverse();
    let mut position = vec![usize::MAX; member.len()];
    order.iter().enumerate().for_each(|(k, &i)| position[i] = k);
    let position = &position;
    let bandwidth =
        order.iter().flat_map(|&j| adjacent(j).map(move |i| position[i].abs_diff(position[j]))).max().unwrap_or(0);
    (order, bandwidth)
}

/// LU with partial pivoting of a band matrix (LAPACK `dgbtf2`/`dgbtrs`),
/// column-major band storage with room for the pivoting fill; or, when
/// the band is symmetric, L D Lᵀ without pivoting in its lower half (the
/// signs of D are the band's inertia).
#[derive(Clone, Debug)]
struct BandLu {
    n: usize,
    kl: usize,
    ku: usize,
    ab: Vec<f64>,
    piv: Vec<usize>,
    /// 1/U_jj (1/D_jj for L D Lᵀ), so that the solves multiply.
    inv_diag: Vec<f64>,
    /// Whether the factors are L D Lᵀ.
    ldl: bool,
}

/// Pivot of L D Lᵀ below which (relative to the band's largest entry) the
/// band falls back to pivoted LU; the factors are then checked by the
/// backward error of a solve.
const LDL_PIVOT: f64 = 1e-13;

impl BandLu {
    fn new(n: usize, kl: usize, ku: usize) -> Self {
        Self { n, kl, ku, ab: vec![0.0; (2 * kl + ku + 1) * n], piv: vec![0; n], inv_diag: vec![0.0; n], ldl: false }
    }

    /// Whether the band holds a symmetric matrix (to rounding: the
    /// assembled Hessians are symmetric by construction, AD jets to a few
    /// ulps).
    fn is_symmetric(&self) -> bool {
        if self.kl != self.ku {
            return false;
        }
        let ld = self.ldab();
        let kv = self.kl + self.ku;
        (0..self.n).all(|j| {
            (1..=self.kl.min(self.n - 1 - j)).all(|k| {
                // A(j + k, j) and A(j, j + k).
                let (low, up) = (self.ab[kv + k + j * ld], self.ab[kv - k + (j + k) * ld]);
                (low - up).abs() <= 1e-13 * (low.abs() + up.abs())
            })
        })
    }

    /// L D Lᵀ in place; `None` (the band overwritten) when a pivot is
    /// below [`LDL_PIVOT`] relative to the largest entry, else the smallest
    /// |pivot| relative to the largest and where it is.
    fn factor_ldl(&mut self) -> Option<(f64, usize)> {
        match self.kl {
            3 => self.factor_ldl_with(3),
            kl => self.factor_ldl_with(kl),
        }
    }

    #[inline(always)]
    fn factor_ldl_with(&mut self, kl: usize) -> Option<(f64, usize)> {
        let mut pivots = self.ldl_pivots(kl);
        for j in 0..self.n {
            if !self.ldl_column(j, kl, &mut pivots) {
                return None;
            }
        }
        self.ldl = true;
        Some(pivots.relative())
    }

    /// The pivot bookkeeping of an L D Lᵀ factorisation of the band as it
    /// is (kl = ku: a symmetric band).
    fn ldl_pivots(&self, kl: usize) -> LdlPivots {
        let (ld, kv) = (3 * kl + 1, 2 * kl);
        debug_assert_eq!((self.kl, self.ku), (kl, kl));
        // The largest entry, over the diagonal and the lower band (symmetric).
        let scale = abs_max(self.ab.chunks_exact(ld).map(|col| &col[kv..=kv + kl]));
        LdlPivots { scale, min: f64::INFINITY, max: 0.0, at: 0 }
    }

    /// Column j of L D Lᵀ: its pivot, the trailing lower triangle's update
    /// and L's column; `false` when the pivot is NaN or below
    /// [`LDL_PIVOT`] relative to the band's largest entry.
    #[inline(always)]
    fn ldl_column(&mut self, j: usize, kl: usize, pivots: &mut LdlPivots) -> bool {
        let (ld, kv) = (3 * kl + 1, 2 * kl);
        let m = kl.min(self.n - 1 - j);
        let col = kv + j * ld;
        let d = self.ab[col];
        // NaN included (the entries were checked finite, d may not be).
        if d.abs().is_nan() || d.abs() <= LDL_PIVOT * pivots.scale {
            return false;
        }
        if d.abs() < pivots.min {
            pivots.min = d.abs();
            pivots.at = j;
        }
        pivots.max = pivots.max.max(d.abs());
        let inv = 1.0 / d;
        self.inv_diag[j] = inv;
        // Trailing lower triangle: A(i, k) −= A(i, j) A(k, j) / d, each
        // entry once (unrolled for a full column of half-bandwidth 3).
        if kl == 3 && m == 3 {
            let a: [f64; 3] = self.ab[col + 1..col + 4].try_into().expect("a band column");
            for k in 1..=3 {
                let lk = a[k - 1] * inv;
                let ck = kv + (j + k) * ld;
                for (t, &ai) in self.ab[ck..ck + 4 - k].iter_mut().zip(&a[k - 1..]) {
                    *t -= ai * lk;
                }
            }
        } else {
            for k in 1..=m {
                let lk = self.ab[col + k] * inv;
                let ck = kv + (j + k) * ld;
                for i in k..=m {
                    self.ab[ck + i - k] -= self.ab[col + i] * lk;
                }
            }
        }
        for k in 1..=m {
            self.ab[col + k] *= inv;
        }
        true
    }

    fn ldab(&self) -> usize {
        2 * self.kl + self.ku + 1
    }

    /// Position of A(i, j) in the band storage (|i − j| within the band).
    fn at(&self, i: usize, j: usize) -> usize {
        self.kl + self.ku + i - j + j * self.ldab()
    }

    /// Factor in place; returns the smallest |pivot| relative to the
    /// largest, and where it is.
    fn factor(&mut self) -> Result<(f64, usize), LinearError> {
        // The curves' chains have half-bandwidth 3: a copy of the loop with
        // the bounds known at compile time (unrolled, no bound checks).
        match (self.kl, self.ku) {
            (3, 3) => self.factor_with(3, 3),
            (kl, ku) => self.factor_with(kl, ku),
        }
    }

    #[inline(always)]
    fn factor_with(&mut self, kl: usize, ku: usize) -> Result<(f64, usize), LinearError> {
        let n = self.n;
        let ld = 2 * kl + ku + 1;
        let kv = kl + ku;
        let mut ju = 0;
        let (mut pmin, mut pmax, mut at) = (f64::INFINITY, 0.0f64, 0);
        for j in 0..n {
            let km = kl.min(n - 1 - j);
            let col = j * ld;
            let mut jp = 0;
            let mut best = self.ab[kv + col].abs();
            for k in 1..=km {
                let v = self.ab[kv + k + col].abs();
                if v > best {
                    best = v;
                    jp = k;
                }
            }
            self.piv[j] = j + jp;
            if best == 0.0 {
                return Err(LinearError::Singular(j));
            }
            if best < pmin {
                pmin = best;
                at = j;
            }
            pmax = pmax.max(best);
            ju = ju.max((j + ku + jp).min(n - 1));
            if jp != 0 {
                for c in j..=ju {
                    let base = kv + c * ld;
                    self.ab.swap(base + j - c, base + j + jp - c);
                }
            }
            let inv = 1.0 / self.ab[kv + col];
            self.inv_diag[j] = inv;
            if km > 0 {
                for k in 1..=km {
                    self.ab[kv + k + col] *= inv;
                }
                for c in j + 1..=ju {
                    let base = kv + c * ld;
                    let a = self.ab[base + j - c];
                    if a != 0.0 {
                        for k in 1..=km {
                            self.ab[base + j + k - c] -= self.ab[kv + k + col] * a;
                        }
                    }
                }
            }
        }
        Ok((pmin / pmax, at))
    }

    /// Solve in place with the factors.
    fn solve(&self, b: &mut [f64]) {
        self.solve_multi(b, 1);
    }

    /// Solve in place for `k` right-hand sides stored row-major
    /// (entry (l, t) of the n × k block at l·k + t).
    fn solve_multi(&self, b: &mut [f64], k: usize) {
        match (self.kl, self.ku, k) {
            (3, 3, 1) => self.solve_multi_with(b, 3, 3, 1),
            (3, 3, 3) => self.solve_multi_with(b, 3, 3, 3),
            (3, 3, 4) => self.solve_multi_with(b, 3, 3, 4),
            (3, 3, 5) => self.solve_multi_with(b, 3, 3, 5),
            (kl, ku, k) => self.solve_multi_with(b, kl, ku, k),
        }
    }

    #[inline(always)]
    fn solve_multi_with(&self, b: &mut [f64], kl: usize, ku: usize, k: usize) {
        if self.ldl {
            return self.solve_ldl_with(b, kl, k);
        }
        let n = self.n;
        let ld = 2 * kl + ku + 1;
        let kv = kl + ku;
        debug_assert_eq!(b.len(), n * k);
        for j in 0..n {
            let l = self.piv[j];
            if l != j {
                for t in 0..k {
                    b.swap(l * k + t, j * k + t);
                }
            }
            self.eliminate_below(b, j, kl, ld, kv, k);
        }
        for j in (0..n).rev() {
            let colbase = j * ld + kv;
            let inv = self.inv_diag[j];
            let (head, tail) = b.split_at_mut(j * k);
            let bj = &mut tail[..k];
            bj.iter_mut().for_each(|v| *v *= inv);
            let i0 = j.saturating_sub(kv);
            for (i, rows) in (i0..j).zip(head[i0 * k..].chunks_exact_mut(k)) {
                let u = self.ab[colbase + i - j];
                if u != 0.0 {
                    for (r, v) in rows.iter_mut().zip(bj.iter()) {
                        *r -= u * v;
                    }
                }
            }
        }
    }

    /// Row j of a unit lower-triangular forward solve, shared by LU (after
    /// its interchange) and L D Lᵀ: b_i −= L(i, j) b_j for the band below j,
    /// over the k right-hand sides stored row-major.
    #[inline(always)]
    fn eliminate_below(&self, b: &mut [f64], j: usize, kl: usize, ld: usize, kv: usize, k: usize) {
        let col = &self.ab[j * ld + kv + 1..j * ld + kv + 1 + kl.min(self.n - 1 - j)];
        let (head, tail) = b.split_at_mut((j + 1) * k);
        let bj = &head[j * k..];
        for (m, rows) in col.iter().zip(tail.chunks_exact_mut(k)) {
            for (r, v) in rows.iter_mut().zip(bj) {
                *r -= m * v;
            }
        }
    }

    /// [`BandLu::solve_multi`] with L D Lᵀ factors (ku = kl; dispatched
    /// there with the bounds known at compile time).
    #[inline(always)]
    fn solve_ldl_with(&self, b: &mut [f64], kl: usize, k: usize) {
        let n = self.n;
        let (ld, kv) = (3 * kl + 1, 2 * kl);
        debug_assert_eq!(b.len(), n * k);
        // L y = b.
        for j in 0..n {
            self.eliminate_below(b, j, kl, ld, kv, k);
        }
        // D z = y, Lᵀ x = z.
        for j in (0..n).rev() {
            let col = &self.ab[j * ld + kv + 1..j * ld + kv + 1 + kl.min(n - 1 - j)];
            let inv = self.inv_diag[j];
            let (head, tail) = b.split_at_mut((j + 1) * k);
            let bj = &mut head[j * k..];
            bj.iter_mut().for_each(|v| *v *= inv);
            for (l, rows) in col.iter().zip(tail.chunks_exact(k)) {
                for (v, r) in bj.iter_mut().zip(rows) {
                    *v -= l * r;
                }
            }
        }
    }

    /// L y = b in place for one right-hand side of the L D Lᵀ factors,
    /// whose entries above row `from` are zero (skipped).
    fn forward_ldl(&self, b: &mut [f64], from: usize) {
        match self.kl {
            3 => self.forward_ldl_with(b, from, 3),
            kl => self.forward_ldl_with(b, from, kl),
        }
    }

    #[inline(always)]
    fn forward_ldl_with(&self, b: &mut [f64], from: usize, kl: usize) {
        let (ld, kv) = (3 * kl + 1, 2 * kl);
        for j in from..self.n {
            self.eliminate_below(b, j, kl, ld, kv, 1);
        }
    }

    /// D z = y, Lᵀ x = z in place for one right-hand side (the second half
    /// of an L D Lᵀ solve).
    fn backward_ldl(&self, b: &mut [f64]) {
        match self.kl {
            3 => self.backward_ldl_with(b, 3),
            kl => self.backward_ldl_with(b, kl),
        }
    }

    #[inline(always)]
    fn backward_ldl_with(&self, b: &mut [f64], kl: usize) {
        for j in (0..self.n).rev() {
            self.backward_ldl_row(b, j, kl);
        }
    }

    /// Row j of [`BandLu::backward_ldl`].
    #[inline(always)]
    fn backward_ldl_row(&self, b: &mut [f64], j: usize, kl: usize) {
        let (ld, kv) = (3 * kl + 1, 2 * kl);
        let m = kl.min(self.n - 1 - j);
        let dot: f64 =
            self.ab[j * ld + kv + 1..j * ld + kv + 1 + m].iter().zip(&b[j + 1..j + 1 + m]).map(|(l, r)| l * r).sum();
        b[j] = b[j] * self.inv_diag[j] - dot;
    }
}

/// The half-bandwidth whose chains [`forward_ldl_lockstep`] and
/// [`backward_ldl_lockstep`] interleave (the caps' and the meniscus's).
const LOCKSTEP_KL: usize = 3;

/// [`BandLu::forward_ldl`] for several right-hand sides `(factors, b,
/// from)` of L D Lᵀ factors of half-bandwidth [`LOCKSTEP_KL`] in lockstep,
/// row by row (each b zero above its row `from`, skipped there). Each
/// substitution is a chain of dependent operations, bound by their latency
/// alone; the chains are independent, and interleaved their latencies
/// overlap. Each gets the operations of its own substitution: the same
/// bits as one after the other.
fn forward_ldl_lockstep(chains: &mut [(&BandLu, &mut [f64], usize)]) {
    const KL: usize = LOCKSTEP_KL;
    let (ld, kv) = (3 * KL + 1, 2 * KL);
    let n = chains.iter().map(|(lu, _, _)| lu.n).max().unwrap_or(0);
    let start = chains.iter().map(|c| c.2).min().unwrap_or(0);
    for j in start..n {
        for (lu, y, from) in chains.iter_mut() {
            if j < *from {
                continue;
            }
            if j + KL < lu.n {
                // A full column of L: b_{j+i} −= L(j+i, j) b_j (written out
                // here: through `eliminate_below`, even with this fast path
                // inside it, the solve was 9 % slower).
                let l: &[f64; KL] = lu.ab[j * ld + kv + 1..][..KL].try_into().expect("a band column");
                let (head, tail) = y.split_at_mut(j + 1);
                let bj = head[j];
                for (r, m) in tail[..KL].iter_mut().zip(l) {
                    *r -= m * bj;
                }
            } else if j < lu.n {
                lu.eliminate_below(y, j, KL, ld, kv, 1);
            }
        }
    }
}

/// [`BandLu::backward_ldl`] for several chains in lockstep, as
/// [`forward_ldl_lockstep`].
fn backward_ldl_lockstep(chains: &mut [(&BandLu, &mut [f64], usize)]) {
    const KL: usize = LOCKSTEP_KL;
    let (ld, kv) = (3 * KL + 1, 2 * KL);
    let n = chains.iter().map(|(lu, _, _)| lu.n).max().unwrap_or(0);
    for s in 0..n {
        for (lu, y, _) in chains.iter_mut() {
            if s >= KL && s < lu.n {
                // A full row of Lᵀ, summed as `Iterator::sum` does (written
                // out for the reason of the forward pass's).
                let j = lu.n - 1 - s;
                let l: &[f64; KL] = lu.ab[j * ld + kv + 1..][..KL].try_into().expect("a band column");
                let r: &[f64; KL] = y[j + 1..][..KL].try_into().expect("rows below j");
                let dot = -0.0 + l[0] * r[0] + l[1] * r[1] + l[2] * r[2];
                y[j] = y[j] * lu.inv_diag[j] - dot;
            } else if s < lu.n {
                lu.backward_ldl_row(y, lu.n - 1 - s, KL);
            }
        }
    }
}

/// Pivot bookkeeping of an L D Lᵀ factorisation.
struct LdlPivots {
    /// The band's largest entry.
    scale: f64,
    min: f64,
    max: f64,
    /// Where the smallest |pivot| is.
    at: usize,
}

impl LdlPivots {
    /// The smallest |pivot| relative to the largest, and where it is.
    fn relative(&self) -> (f64, usize) {
        (self.min / self.max, self.at)
    }
}

/// [`BandLu::factor_ldl`] of several symmetric bands of half-bandwidth
/// [`LOCKSTEP_KL`] in lockstep, column by column: a factorisation is a
/// chain of dependent operations (each pivot's division waits for the
/// previous column's update), and the bands' chains overlap. Each band gets
/// the operations of its own factorisation: the same bits and results as
/// one after the other.
fn factor_ldl_lockstep(bands: &mut [&mut BandLu]) -> Vec<Option<(f64, usize)>> {
    let mut pivots: Vec<Option<LdlPivots>> = bands.iter().map(|b| Some(b.ldl_pivots(LOCKSTEP_KL))).collect();
    let n = bands.iter().map(|b| b.n).max().unwrap_or(0);
    for j in 0..n {
        for (band, p) in bands.iter_mut().zip(pivots.iter_mut()) {
            if let Some(piv) = p
                && j < band.n
                && !band.ldl_column(j, LOCKSTEP_KL, piv)
            {
                *p = None;
            }
        }
    }
    bands
        .iter_mut()
        .zip(pivots)
        .map(|(band, p)| {
            band.ldl = p.is_some();
            p.map(|p| p.relative())
        })
        .collect()
}

/// Σ_{i ≥ from} a_i b_i d_i of each `(a, b, from)` (a and b at least as
/// long as d), summed in row order from −0.0 as `Iterator::sum` adds: the
/// bits of one sum after the other. Each sum alone is a chain of dependent
/// additions; in groups of four with similar starts (sorted by `from`)
/// their common rows run in lockstep, four chains that overlap.
fn weighted_dots(terms: &[(&[f64], &[f64], usize)], d: &[f64]) -> Vec<f64> {
    let n = d.len();
    let sum = |(a, b, from): (&[f64], &[f64], usize), to: usize| -> f64 {
        (from.min(to)..to).fold(-0.0, |s, i| s + a[i] * b[i] * d[i])
    };
    let mut order: Vec<usize> = (0..terms.len()).collect();
    order.sort_by_key(|&u| terms[u].2);
    let mut out = vec![0.0; terms.len()];
    for group in order.chunks(4) {
        let [u0, u1, u2, u3] = match *group {
            [u0, u1, u2, u3] => [u0, u1, u2, u3],
            _ => {
                group.iter().for_each(|&u| out[u] = sum(terms[u], n));
                continue;
            }
        };
        // Each sum's own first rows, then the rows all four share.
        let hi = terms[u3].2.min(n);
        let mut acc = [u0, u1, u2, u3].map(|u| sum(terms[u], hi));
        let [(a0, b0, _), (a1, b1, _), (a2, b2, _), (a3, b3, _)] = [u0, u1, u2, u3].map(|u| terms[u]);
        let (a0, b0, a1, b1) = (&a0[hi..n], &b0[hi..n], &a1[hi..n], &b1[hi..n]);
        let (a2, b2, a3, b3) = (&a2[hi..n], &b2[hi..n], &a3[hi..n], &b3[hi..n]);
        for (i, di) in d[hi..].iter().enumerate() {
            acc[0] += a0[i] * b0[i] * di;
            acc[1] += a1[i] * b1[i] * di;
            acc[2] += a2[i] * b2[i] * di;
            acc[3] += a3[i] * b3[i] * di;
        }
        for (u, a) in [u0, u1, u2, u3].into_iter().zip(acc) {
            out[u] = a;
        }
    }
    out
}

/// max |v| over the entries of `slices` (0 when there are none; NaN when
/// one is NaN). A pass of four lanes of `if |v| > m { m = |v| }`, which
/// compiles to a packed maximum but passes over a NaN, beside four lanes of
/// Σ 0·v, zero unless an entry is infinite or NaN; only then a second pass
/// on the magnitudes' bit patterns as unsigned integers, whose order is that
/// of the magnitudes with every NaN above infinity. (A running `f64::max`
/// was a third of the band factorisation's time; the integer pass alone is
/// 2.5× slower than the packed one on x86-64's baseline SSE2, which has no
/// 64-bit integer maximum.)
pub(crate) fn abs_max<'a>(slices: impl Iterator<Item = &'a [f64]> + Clone) -> f64 {
    let (mut lanes, mut zero) = ([0.0f64; 4], [0.0f64; 4]);
    let take = |(m, z): (&mut f64, &mut f64), v: &f64| {
        let a = v.abs();
        *m = if a > *m { a } else { *m };
        *z += v * 0.0;
    };
    for slice in slices.clone() {
        let mut quads = slice.chunks_exact(4);
        for q in &mut quads {
            lanes.iter_mut().zip(zero.iter_mut()).zip(q).for_each(|(l, v)| take(l, v));
        }
        lanes.iter_mut().zip(zero.iter_mut()).zip(quads.remainder()).for_each(|(l, v)| take(l, v));
    }
    if zero.iter().all(|z| *z == 0.0) {
        return lanes.into_iter().fold(0.0, |m, a| if a > m { a } else { m });
    }
    const MAGNITUDE: u64 = !(1 << 63);
    let bits = slices.flatten().fold(0u64, |m, v| m.max(v.to_bits() & MAGNITUDE));
    f64::from_bits(bits)
}

/// (slot in the value array, position in the destination block).
type Scatter = Vec<(usize, usize)>;

/// Block elimination: band LU per chain, then the dense Schur complement
/// of the border, S = A_BB − Σ_c A_Bc A_cc⁻¹ A_cB.
#[derive(Clone, Debug)]
struct ChainSolver {
    blocks: Vec<Block>,
    border: Vec<usize>,
    to_schur: Scatter,
    schur: Vec<f64>,
    schur_piv: Vec<usize>,
    /// faer's blocked LU of the Schur complement when the border is large
    /// (many contact nodes), where the unblocked [`dense_lu`] dominates.
    schur_lu: Option<PartialPivLu<f64>>,
    /// Negative eigenvalues of the last factorisation, when it was asked
    /// to count them and every chain was factored by L D Lᵀ.
    negative: Option<usize>,
    /// Slots this solver does not represent (optional couplings that were
    /// zero when it was built): they must be zero in the matrix it factors.
    skipped: Vec<usize>,
}

/// One chain c of a [`ChainSolver`]: its band, its couplings to the border
/// and their elimination.
#[derive(Clone, Debug)]
struct Block {
    /// Global indices, in band order.
    chain: Vec<usize>,
    /// Entries of the band and of A_cB.
    to_band: Scatter,
    to_cb: Scatter,
    /// The entries of A_Bc as (slot, border row, chain row).
    to_bc: Vec<(usize, usize, usize)>,
    lu: BandLu,
    /// A_cB on the border columns `cols` that touch the chain, overwritten
    /// by X_c = A_cc⁻¹ A_cB; n_c × k_c, row-major.
    cb: Vec<f64>,
    /// Values of A_Bc in `to_bc` order (sparse: only the border rows next
    /// to a chain row couple to it).
    bc: Vec<f64>,
    /// Border columns with an entry in the chain.
    cols: Vec<usize>,
    /// Per local border column: the first chain row with an entry of A_cB
    /// (the column is zero above it).
    first: Vec<usize>,
    /// When A_Bc has the transposed pattern of A_cB: for each entry of A_Bc
    /// (in `to_bc` order) the position of its transpose in `cb`.
    partner: Option<Vec<usize>>,
    /// Whether the last factorisation eliminated the chain symmetrically
    /// (L D Lᵀ and A_Bc = A_cBᵀ): then `w` holds W_c = L_c⁻¹ A_cB and
    /// S −= W_cᵀ D_c⁻¹ W_c, else `cb` holds X_c.
    symmetric: bool,
    /// W_c column-major, n_c × k_c (the rows above `first` unused).
    w: Vec<f64>,
    /// Smallest relative pivot of the last factorisation, and where.
    pivot: (f64, usize),
    /// The chain's share of the Schur complement from the last
    /// factorisation, as (position in S, value to subtract) in the order a
    /// serial elimination subtracts them.
    update: Vec<(usize, f64)>,
}

#[derive(Clone, Copy)]
enum Pos {
    Chain(usize, usize),
    Border(usize),
}

impl ChainSolver {
    /// `None` when `pattern` does not have `structure` (apart from the slots
    /// flagged in `optional`, which are skipped where they do not fit).
    fn new(pattern: &Pattern, structure: &Structure, optional: &[bool]) -> Option<Self> {
        let n = pattern.dim();
        let mut pos = vec![None; n];
        for (c, chain) in structure.chains.iter().enumerate() {
            for (l, &i) in chain.iter().enumerate() {
                pos[i] = Some(Pos::Chain(c, l));
            }
        }
        for (k, &i) in structure.border.iter().enumerate() {
            pos[i] = Some(Pos::Border(k));
        }
        let pos: Vec<Pos> = pos.into_iter().collect::<Option<_>>()?;
        let nb = structure.border.len();
        let kb = &structure.bandwidths;
        let nchains = structure.chains.len();
        let lu: Vec<BandLu> = structure.chains.iter().zip(kb).map(|(c, &k)| BandLu::new(c.len(), k, k)).collect();
        // Which border columns touch each chain, and their local index.
        let mut touches = vec![vec![false; nb]; nchains];
        for j in 0..n {
            if let Pos::Border(k) = pos[j] {
                for &i in pattern.column(j) {
                    if let Pos::Chain(c, _) = pos[i] {
                        touches[c][k] = true;
                    }
                }
            }
        }
        let cols: Vec<Vec<usize>> = touches.iter().map(|t| (0..nb).filter(|&j| t[j]).collect()).collect();
        let local: Vec<Vec<usize>> = cols
            .iter()
            .map(|c| {
                let mut m = vec![usize::MAX; nb];
                c.iter().enumerate().for_each(|(t, &j)| m[j] = t);
                m
            })
            .collect();
        let (mut to_band, mut to_cb, mut to_bc) =
            (vec![Vec::new(); nchains], vec![Vec::new(); nchains], vec![Vec::new(); nchains]);
        let mut to_schur = Vec::new();
        let mut skipped = Vec::new();
        for j in 0..n {
            for (i, slot) in pattern.column_slots(j) {
                match (pos[i], pos[j]) {
                    (Pos::Chain(ci, li), Pos::Chain(cj, lj)) => {
                        if ci != cj || li.abs_diff(lj) > kb[ci] {
                            if optional.get(slot).is_some_and(|&o| o) {
                                skipped.push(slot);
                                continue;
                            }
                            return None;
                        }
                        to_band[ci].push((slot, lu[ci].at(li, lj)));
                    }
                    (Pos::Chain(c, l), Pos::Border(k)) => to_cb[c].push((slot, l * cols[c].len() + local[c][k])),
                    (Pos::Border(k), Pos::Chain(c, l)) => to_bc[c].push((slot, k, l)),
                    (Pos::Border(a), Pos::Border(b)) => to_schur.push((slot, a + b * nb)),
                }
            }
        }
        let blocks = lu
            .into_iter()
            .zip(to_band)
            .zip(to_cb)
            .zip(to_bc)
            .zip(cols)
            .enumerate()
            .map(|(c, ((((lu, to_band), to_cb), to_bc), cols))| {
                let chain = structure.chains[c].clone();
                let k = cols.len();
                let mut first = vec![chain.len(); k];
                to_cb.iter().for_each(|&(_, p)| first[p % k] = first[p % k].min(p / k));
                // Which (row, column) positions of A_cB are in the pattern.
                let mut present = vec![false; chain.len() * k];
                to_cb.iter().for_each(|&(_, p)| present[p] = true);
                let distinct = present.iter().filter(|&&b| b).count();
                let partner: Option<Vec<usize>> = to_bc
                    .iter()
                    .map(|&(_, row, l)| {
                        let t = local[c][row];
                        (t != usize::MAX && present[l * k + t]).then_some(l * k + t)
                    })
                    .collect();
                let cb = vec![0.0; chain.len() * k];
                Block {
                    bc: vec![0.0; to_bc.len()],
                    partner: partner.filter(|p| p.len() == distinct),
                    w: cb.clone(),
                    cb,
                    chain,
                    to_band,
                    to_cb,
                    to_bc,
                    lu,
                    cols,
                    first,
                    symmetric: false,
                    pivot: (1.0, 0),
                    update: Vec::new(),
                }
            })
            .collect();
        Some(Self {
            blocks,
            border: structure.border.clone(),
            to_schur,
            schur: vec![0.0; nb * nb],
            schur_piv: vec![0; nb],
            schur_lu: None,
            negative: None,
            skipped,
        })
    }

    /// Whether every slot this solver skips is zero in `vals`.
    fn represents(&self, vals: &[f64]) -> bool {
        self.skipped.iter().all(|&k| vals[k] == 0.0)
    }

    /// Factor `vals`: each symmetric chain by L D Lᵀ (no pivoting, about
    /// half the work of pivoted band LU, whose U has bandwidth kl + ku),
    /// pivoted LU where a chain is not symmetric or a pivot is below
    /// [`LDL_PIVOT`]; with `inertia` the negative eigenvalues are counted.
    /// The second chain (Γ2's in a state) is factored on the helper thread
    /// of [`crate::parallel`] while this one factors the others (in
    /// lockstep, [`Block::factor_all`]); their shares of S are then
    /// subtracted in chain order, as serially.
    fn factor(&mut self, vals: &[f64], inertia: bool) -> Result<(), LinearError> {
        self.factor_beside(vals, inertia, || ())
    }

    /// [`ChainSolver::factor`], running `beside` on the thread with the
    /// shorter half: on the helper after Γ2's chain, or, with a fourth
    /// (contact) chain, which the helper takes too, here after the Γ1/Γ3
    /// lockstep pair.
    fn factor_beside(&mut self, vals: &[f64], inertia: bool, beside: impl FnOnce() + Send) -> Result<(), LinearError> {
        let nb = self.border.len();
        let results = match self.blocks.as_mut_slice() {
            [first, second, third, rest @ ..] if !rest.is_empty() => {
                // A contact chain (a fourth, of a wider band): on the helper
                // after Γ2's, `beside` here after the lockstep pair.
                let (mut here, mut there) = (Ok(()), Ok(()));
                crate::parallel::join(
                    || {
                        here = Block::factor_all(&mut [&mut *first, &mut *third], vals, nb);
                        beside();
                    },
                    || {
                        let mut theirs: Vec<&mut Block> =
                            std::iter::once(&mut *second).chain(rest.iter_mut()).collect();
                        there = Block::factor_all(&mut theirs, vals, nb);
                    },
                );
                [here, there]
            }
            [first, second, rest @ ..] => {
                let (mut here, mut there) = (Ok(()), Ok(()));
                crate::parallel::join(
                    || {
                        let mut mine: Vec<&mut Block> = std::iter::once(&mut *first).chain(rest.iter_mut()).collect();
                        here = Block::factor_all(&mut mine, vals, nb);
                    },
                    || {
                        there = second.factor(vals, nb);
                        beside();
                    },
                );
                [here, there]
            }
            blocks => {
                beside();
                [blocks.iter_mut().try_for_each(|b| b.factor(vals, nb)), Ok(())]
            }
        };
        results.into_iter().collect::<Result<(), _>>()?;
        self.schur.fill(0.0);
        self.to_schur.iter().for_each(|&(k, p)| self.schur[p] = vals[k]);
        for b in &self.blocks {
            for &(p, v) in &b.update {
                self.schur[p] -= v;
            }
        }
        // Sylvester's law over the block elimination: the inertia of the
        // matrix is the chains' (their L D Lᵀ pivots) plus the Schur
        // complement's (the symmetric border block, small and dense).
        self.negative = (inertia && self.blocks.iter().all(|b| b.lu.ldl)).then(|| {
            let chains: usize = self.blocks.iter().map(|b| b.lu.inv_diag.iter().filter(|d| **d < 0.0).count()).sum();
            let s = nalgebra::DMatrix::from_fn(nb, nb, |i, j| 0.5 * (self.schur[i + j * nb] + self.schur[j + i * nb]));
            chains + s.symmetric_eigenvalues().iter().filter(|v| **v < 0.0).count()
        });
        if nb < BLOCKED_BORDER {
            return dense_lu(&mut self.schur, &mut self.schur_piv, nb);
        }
        let lu = MatRef::from_column_major_slice(&self.schur, nb, nb).partial_piv_lu();
        if let Some(k) = (0..nb).find(|&k| lu.U()[(k, k)] == 0.0) {
            return Err(LinearError::Singular(k));
        }
        self.schur_lu = Some(lu);
        Ok(())
    }

    fn solve(&self, b: &mut [f64]) {
        let nb = self.border.len();
        let mut g: Vec<f64> = self.border.iter().map(|&i| b[i]).collect();
        let mut ys: Vec<Vec<f64>> = self.blocks.iter().map(|blk| blk.chain.iter().map(|&i| b[i]).collect()).collect();
        // The symmetric chains of the common half-bandwidth substituted in
        // lockstep, the others one by one (each chain's operations in their
        // order: the bits of a solve chain after chain).
        let lockstep = |blk: &Block| blk.symmetric && blk.lu.kl == LOCKSTEP_KL;
        let mut batch: Vec<(&BandLu, &mut [f64], usize)> = Vec::with_capacity(self.blocks.len());
        for (blk, y) in self.blocks.iter().zip(ys.iter_mut()) {
            if lockstep(blk) {
                batch.push((&blk.lu, y, 0));
            } else if blk.symmetric {
                blk.lu.forward_ldl(y, 0);
            } else {
                blk.lu.solve(y);
            }
        }
        forward_ldl_lockstep(&mut batch);
        drop(batch);
        for (blk, y) in self.blocks.iter().zip(&ys) {
            if blk.symmetric {
                // z = L⁻¹ b_c; g −= Wᵀ D⁻¹ z, four columns at a time.
                let n = blk.chain.len();
                let terms: Vec<_> =
                    blk.first.iter().enumerate().map(|(t, &from)| (&blk.w[t * n..(t + 1) * n], &y[..], from)).collect();
                for (&j, dot) in blk.cols.iter().zip(weighted_dots(&terms, &blk.lu.inv_diag)) {
                    g[j] -= dot;
                }
            } else {
                for (&a, &(_, row, l)) in blk.bc.iter().zip(&blk.to_bc) {
                    g[row] -= a * y[l];
                }
            }
        }
        if nb < BLOCKED_BORDER {
            dense_solve(&self.schur, &self.schur_piv, nb, &mut g);
        } else {
            let lu = self.schur_lu.as_ref().expect("factored");
            lu.solve_in_place_with_conj(Conj::No, MatMut::from_column_major_slice_mut(&mut g, nb, 1));
        }
        let mut batch: Vec<(&BandLu, &mut [f64], usize)> = Vec::with_capacity(self.blocks.len());
        for (blk, y) in self.blocks.iter().zip(ys.iter_mut()) {
            let k = blk.cols.len();
            if blk.symmetric {
                // y_c = L⁻ᵀ D⁻¹ (z − W g_B).
                let n = blk.chain.len();
                for (t, (&j, &from)) in blk.cols.iter().zip(&blk.first).enumerate() {
                    let gj = g[j];
                    for (v, a) in y[from..].iter_mut().zip(&blk.w[t * n + from..(t + 1) * n]) {
                        *v -= a * gj;
                    }
                }
                if lockstep(blk) {
                    batch.push((&blk.lu, y, 0));
                } else {
                    blk.lu.backward_ldl(y);
                }
            } else if k > 0 {
                let xb: Vec<f64> = blk.cols.iter().map(|&j| g[j]).collect();
                for (yl, x) in y.iter_mut().zip(blk.cb.chunks_exact(k)) {
                    *yl -= x.iter().zip(&xb).map(|(a, b)| a * b).sum::<f64>();
                }
            }
        }
        backward_ldl_lockstep(&mut batch);
        drop(batch);
        for (blk, y) in self.blocks.iter().zip(&ys) {
            for (&i, v) in blk.chain.iter().zip(y) {
                b[i] = *v;
            }
        }
        for (&i, v) in self.border.iter().zip(&g) {
            b[i] = *v;
        }
    }

    /// Global indices around the worst pivot of the worst chain: moving
    /// them to the border deflates a (nearly) singular chain block.
    fn worst_pivot_neighbourhood(&self, width: usize) -> Vec<usize> {
        let blk = self.blocks.iter().min_by(|a, b| a.pivot.0.total_cmp(&b.pivot.0)).expect("at least one chain");
        let at = blk.pivot.1;
        let lo = at.saturating_sub(width);
        let hi = (at + width + 1).min(blk.chain.len());
        blk.chain[lo..hi].to_vec()
    }
}

impl Block {
    /// Factor the chain's band from `vals` and eliminate its couplings to
    /// the border (of `nb` unknowns), recording its share of S in `update`.
    fn factor(&mut self, vals: &[f64], nb: usize) -> Result<(), LinearError> {
        Block::factor_all(&mut [self], vals, nb)
    }

    /// [`Block::factor`] of several blocks, their symmetric bands of
    /// half-bandwidth [`LOCKSTEP_KL`] by [`factor_ldl_lockstep`]; stops at
    /// the first block (in order) that fails.
    fn factor_all(blocks: &mut [&mut Block], vals: &[f64], nb: usize) -> Result<(), LinearError> {
        let mut ldl: Vec<Option<(f64, usize)>> = vec![None; blocks.len()];
        let (mut lockstep, mut bands) = (Vec::new(), Vec::new());
        for (u, b) in blocks.iter_mut().enumerate() {
            b.fill(vals);
            if b.lu.is_symmetric() {
                if b.lu.kl == LOCKSTEP_KL {
                    lockstep.push(u);
                    bands.push(&mut b.lu);
                } else {
                    ldl[u] = b.lu.factor_ldl();
                }
            }
        }
        for (u, r) in lockstep.into_iter().zip(factor_ldl_lockstep(&mut bands)) {
            ldl[u] = r;
        }
        blocks.iter_mut().zip(ldl).try_for_each(|(b, ldl)| b.eliminate(ldl, vals, nb))
    }

    /// The chain's band and couplings from `vals`.
    fn fill(&mut self, vals: &[f64]) {
        self.lu.ab.fill(0.0);
        self.cb.fill(0.0);
        self.update.clear();
        self.to_band.iter().for_each(|&(k, p)| self.lu.ab[p] = vals[k]);
        self.to_cb.iter().for_each(|&(k, p)| self.cb[p] = vals[k]);
        for (v, &(k, _, _)) in self.bc.iter_mut().zip(&self.to_bc) {
            *v = vals[k];
        }
        self.lu.ldl = false;
    }

    /// After the band's L D Lᵀ attempt (`ldl`: its pivots, `None` when it
    /// was not symmetric or a pivot too small): pivoted LU instead where it
    /// failed, then the couplings' elimination.
    fn eliminate(&mut self, ldl: Option<(f64, usize)>, vals: &[f64], nb: usize) -> Result<(), LinearError> {
        let k = self.cols.len();
        self.pivot = match ldl {
            Some(p) => p,
            None => {
                // Refill the band the attempt overwrote; pivoted LU.
                self.lu.ab.fill(0.0);
                self.to_band.iter().for_each(|&(k, p)| self.lu.ab[p] = vals[k]);
                self.lu.ldl = false;
                self.lu.factor()?
            }
        };
        self.symmetric = self.lu.ldl && (k == 0 || self.coupling_is_symmetric());
        if k == 0 {
            return Ok(());
        }
        if self.symmetric {
            self.eliminate_symmetric(nb);
            return Ok(());
        }
        self.lu.solve_multi(&mut self.cb, k);
        // S −= A_Bc X_c, over the entries of A_Bc.
        for (&a, &(_, row, l)) in self.bc.iter().zip(&self.to_bc) {
            for (&xl, &col) in self.cb[l * k..(l + 1) * k].iter().zip(&self.cols) {
                self.update.push((row + col * nb, a * xl));
            }
        }
        Ok(())
    }

    /// Whether A_Bc is A_cBᵀ (to the tolerance of [`BandLu::is_symmetric`]).
    fn coupling_is_symmetric(&self) -> bool {
        self.partner.as_ref().is_some_and(|partner| {
            self.bc.iter().zip(partner).all(|(&low, &p)| {
                let up = self.cb[p];
                (low - up).abs() <= 1e-13 * (low.abs() + up.abs())
            })
        })
    }

    /// The chain's share of the Schur complement by symmetric elimination:
    /// W = L⁻¹ A_cB, each column from its first nonzero row, and
    /// S −= Wᵀ D⁻¹ W over the rows where both columns can be nonzero. The
    /// couplings of contact and triple-line neighbours sit near the chain's
    /// end, so this is cheaper than X = A_cc⁻¹ A_cB, whose back
    /// substitution fills every column.
    fn eliminate_symmetric(&mut self, nb: usize) {
        let (n, k) = (self.chain.len(), self.cols.len());
        for (t, col) in self.w.chunks_exact_mut(n).enumerate() {
            for (l, v) in col.iter_mut().enumerate().skip(self.first[t]) {
                *v = self.cb[l * k + t];
            }
        }
        // The columns' substitutions in lockstep where the band allows.
        if self.lu.kl == LOCKSTEP_KL {
            let mut batch: Vec<_> =
                self.w.chunks_exact_mut(n).zip(&self.first).map(|(c, &f)| (&self.lu, c, f)).collect();
            forward_ldl_lockstep(&mut batch);
        } else {
            for (col, &from) in self.w.chunks_exact_mut(n).zip(&self.first) {
                self.lu.forward_ldl(col, from);
            }
        }
        // The dots of the pairs s ≤ t, four at a time, pushed in pair order.
        let (w, inv_d) = (&self.w, &self.lu.inv_diag);
        let pairs: Vec<(usize, usize)> = (0..k).flat_map(|s| (s..k).map(move |t| (s, t))).collect();
        let column = |s: usize| &w[s * n..(s + 1) * n];
        let terms: Vec<_> =
            pairs.iter().map(|&(s, t)| (column(s), column(t), self.first[s].max(self.first[t]))).collect();
        for (&(s, t), dot) in pairs.iter().zip(weighted_dots(&terms, inv_d)) {
            let (i, j) = (self.cols[s], self.cols[t]);
            self.update.push((i + j * nb, dot));
            if s != t {
                self.update.push((j + i * nb, dot));
            }
        }
    }
}

/// An entry of a pattern: (slot, row, column).
type Coupling = (usize, usize, usize);

/// The entries of `pattern` that do not fit the chains of `structure`
/// (across chains or outside a chain's band).
fn optional_couplings(pattern: &Pattern, structure: &Structure) -> Vec<Coupling> {
    let mut at = vec![None; pattern.dim()];
    for (c, chain) in structure.chains.iter().enumerate() {
        for (l, &i) in chain.iter().enumerate() {
            at[i] = Some((c, l));
        }
    }
    pattern
        .entries()
        .filter(|&(i, j, _)| match (at[i], at[j]) {
            (Some((ci, li)), Some((cj, lj))) => ci != cj || li.abs_diff(lj) > structure.bandwidths[ci],
            _ => false,
        })
        .map(|(i, j, k)| (k, i, j))
        .collect()
}

/// Border size from which the Schur complement is factored by faer's
/// blocked, vectorised LU rather than [`dense_lu`] (≈ 100 with contact).
const BLOCKED_BORDER: usize = 32;

/// Dense LU with partial pivoting, column-major n × n, in place.
fn dense_lu(a: &mut [f64], piv: &mut [usize], n: usize) -> Result<(), LinearError> {
    for k in 0..n {
        let p = (k..n).max_by(|&i, &j| a[i + k * n].abs().total_cmp(&a[j + k * n].abs())).unwrap_or(k);
        piv[k] = p;
        if a[p + k * n] == 0.0 {
            return Err(LinearError::Singular(k));
        }
        if p != k {
            for j in 0..n {
                a.swap(k + j * n, p + j * n);
            }
        }
        let inv = 1.0 / a[k + k * n];
        for i in k + 1..n {
            a[i + k * n] *= inv;
        }
        for j in k + 1..n {
            let akj = a[k + j * n];
            if akj != 0.0 {
                for i in k + 1..n {
                    a[i + j * n] -= a[i + k * n] * akj;
                }
            }
        }
    }
    Ok(())
}

/// Solve with [`dense_lu`] factors: its interchanges swap whole rows (L
/// included), so they are all applied to b before the substitutions.
fn dense_solve(a: &[f64], piv: &[usize], n: usize, b: &mut [f64]) {
    for k in 0..n {
        b.swap(k, piv[k]);
    }
    for k in 0..n {
        for i in k + 1..n {
            b[i] -= a[i + k * n] * b[k];
        }
    }
    for k in (0..n).rev() {
        b[k] /= a[k + k * n];
        for i in 0..k {
            b[i] -= a[i + k * n] * b[k];
        }
    }
}

/// Solver of the KKT systems: the block (chains + border) elimination when
/// the pattern has that structure, checked a posteriori by its backward
/// error. When a chain block is (nearly) singular — a cap at its conjugate
/// point, e.g. exactly hemispherical under fixed pressure, where the block
/// elimination loses accuracy although the whole KKT matrix is regular — the
/// unknowns around its worst pivot move to the border and the factorisation
/// is repeated (deflation, still O(N)); faer's sparse LU is the last resort.
///
/// With an adaptive [`Structure`] (contact candidates) the entries that do
/// not fit its chains are optional couplings: a factorisation scans them,
/// takes the unknowns of the nonzero ones into a chain of their own
/// ([`Structure::with_chain`]) and skips the zero ones, and it rebuilds that
/// block structure only when a skipped coupling has become nonzero (a pair
/// came within d̂). Most candidates lie beyond d̂, where their barrier and
/// its Hessian vanish exactly: at the N = 200 benchmark state 58 unknowns in
/// a band of 19 instead of all 212 candidate unknowns in a band of 51.
pub struct KktSolver {
    pattern: Pattern,
    rows: Rows,
    structure: Option<Structure>,
    /// For an adaptive structure: the structure without the optional
    /// couplings, and those couplings.
    optional: Option<(Structure, Vec<Coupling>)>,
    /// The optional slots the current chain solver was built without.
    ignored: Vec<bool>,
    chain: Option<ChainSolver>,
    general: Option<SparseLu>,
    /// The values of the last factorisation, in row order (for the
    /// backward-error residual; [`KktSolver::column_values`] for the rest).
    by_rows: Vec<f64>,
    norm: f64,
    use_general: bool,
}

/// Backward error above which the block elimination is not trusted.
const BACKWARD_TOLERANCE: f64 = 1e-11;

impl KktSolver {
    /// Solver for `pattern`, exploiting `structure` when given and present.
    pub fn new(pattern: &Pattern, structure: Option<&Structure>) -> Self {
        let optional = structure.filter(|s| s.adaptive).map(|s| (s.clone(), optional_couplings(pattern, s)));
        // An adaptive structure is completed at the first factorisation.
        let chain = structure.filter(|s| !s.adaptive).and_then(|s| ChainSolver::new(pattern, s, &[]));
        Self {
            pattern: pattern.clone(),
            rows: Rows::new(pattern),
            structure: structure.cloned(),
            optional,
            ignored: Vec::new(),
            chain,
            general: None,
            by_rows: vec![0.0; pattern.nnz()],
            norm: 0.0,
            use_general: false,
        }
    }

    /// Factor `vals` and count the matrix's negative eigenvalues (its
    /// inertia, by Sylvester's law over the block elimination). `None` where
    /// the factorisation cannot tell: a chain needed pivoted LU (not
    /// symmetric, or a pivot too small for L D Lᵀ), the block elimination
    /// was given up for the sparse LU, or its solve misses the backward
    /// error (checked on the right-hand side A·1).
    ///
    /// Where the contact pairs' chain is the one that L D Lᵀ cannot factor
    /// in its order (a pivot below `LDL_PIVOT` where a pressed pair's
    /// unknowns couple only through the barrier), its unknowns are counted
    /// in the dense border instead, whose inertia comes from the Schur
    /// complement's eigenvalues; the usual structure is factored again
    /// after it, for the caller's solves.
    pub fn negative_eigenvalues(&mut self, vals: &[f64]) -> Result<Option<usize>, LinearError> {
        let counted = self.count_negative(vals)?;
        let contact_chain = self
            .optional
            .as_ref()
            .is_some_and(|(base, _)| self.structure.as_ref().is_some_and(|s| s.chains.len() > base.chains.len()));
        if counted.is_some() || !contact_chain {
            return Ok(counted);
        }
        self.adapt(vals, true);
        let counted = self.count_negative(vals);
        self.adapt(vals, false);
        self.factor_counting(vals, false)?;
        counted
    }

    /// [`KktSolver::negative_eigenvalues`] in the current structure.
    fn count_negative(&mut self, vals: &[f64]) -> Result<Option<usize>, LinearError> {
        let factored = self.factor_counting(vals, true);
        let negative = self.chain.as_mut().and_then(|c| c.negative.take());
        factored?;
        let Some(negative) = negative.filter(|_| !self.use_general) else { return Ok(None) };
        let ones = vec![1.0; self.pattern.dim()];
        let mut b = vec![0.0; ones.len()];
        self.pattern.mul_add(&self.column_values(), &ones, &mut b);
        let mut x = b.clone();
        self.chain.as_ref().expect("structured").solve(&mut x);
        let r = self.residual(&b, &x);
        Ok((self.backward_error(&b, &x, &r) <= BACKWARD_TOLERANCE).then_some(negative))
    }

    /// Whether the block elimination applies to this pattern.
    pub fn is_structured(&self) -> bool {
        self.chain.is_some()
    }

    /// Rebuild the chain solver of an adaptive structure around the
    /// optional couplings that are nonzero in `vals`: their unknowns as a
    /// chain of their own in reverse Cuthill–McKee order (the dense border
    /// when its band would exceed half its size, or with `in_border`), the
    /// zero ones skipped.
    fn adapt(&mut self, vals: &[f64], in_border: bool) {
        let Some((base, optional)) = &self.optional else { return };
        let mut ignored = vec![false; self.pattern.nnz()];
        let mut dofs = Vec::new();
        for &(k, i, j) in optional {
            if vals[k] == 0.0 {
                ignored[k] = true;
            } else {
                dofs.extend([i, j]);
            }
        }
        dofs.sort_unstable();
        dofs.dedup();
        let structure = if dofs.is_empty() {
            base.clone()
        } else {
            Some(base)
                .filter(|_| !in_border)
                .and_then(|base| base.with_chain_ignoring(&self.pattern, &dofs, dofs.len() / 2, &ignored))
                .unwrap_or_else(|| base.with_border(&dofs))
        };
        self.chain = ChainSolver::new(&self.pattern, &structure, &ignored);
        self.structure = Some(structure);
        self.ignored = ignored;
    }

    /// Factor the matrix with values `vals`.
    pub fn factor(&mut self, vals: &[f64]) -> Result<(), LinearError> {
        self.factor_counting(vals, false)
    }

    /// [`KktSolver::factor`], counting the negative eigenvalues of the
    /// block elimination when `inertia` is set.
    fn factor_counting(&mut self, vals: &[f64], inertia: bool) -> Result<(), LinearError> {
        if self.optional.is_some() && !self.chain.as_ref().is_some_and(|c| c.represents(vals)) {
            self.adapt(vals, false);
        }
        // One pass, beside the chains' factorisation (on the thread with
        // the shorter half): the copy in row order, row sums of |a_ij| for
        // ‖A‖∞, finiteness (a NaN or an infinity makes the sums non-finite).
        let mut rows = vec![0.0; self.pattern.dim()];
        let (by_rows, order) = (&mut self.by_rows, &self.rows);
        let mut beside = || order.gather(vals, by_rows, &mut rows);
        let chain_failed = match &mut self.chain {
            Some(c) => c.factor_beside(vals, inertia, beside).is_err(),
            None => {
                beside();
                true
            }
        };
        if rows.iter().any(|r| !r.is_finite()) {
            return Err(LinearError::Backend("non-finite matrix entry".into()));
        }
        self.norm = abs_max(std::iter::once(&rows[..]));
        self.use_general = chain_failed;
        if self.use_general {
            self.factor_general()?;
        }
        Ok(())
    }

    fn factor_general(&mut self) -> Result<(), LinearError> {
        if self.general.is_none() {
            self.general = Some(SparseLu::new(&self.pattern)?);
        }
        self.use_general = true;
        let vals = self.column_values();
        self.general.as_mut().unwrap().factor(&vals)
    }

    /// The values of the last factorisation in the pattern's slots (for
    /// the rare refactorisations: deflation, the sparse LU, the inertia
    /// check's product).
    fn column_values(&self) -> Vec<f64> {
        let mut vals = vec![0.0; self.by_rows.len()];
        self.rows.slot.iter().zip(&self.by_rows).for_each(|(&k, v)| vals[k] = *v);
        vals
    }

    /// Solve A x = rhs in place.
    pub fn solve(&mut self, rhs: &mut [f64]) -> Result<(), LinearError> {
        let b = rhs.to_vec();
        for _deflation in 0..4 {
            if self.use_general {
                break;
            }
            let chain = self.chain.as_ref().unwrap();
            rhs.copy_from_slice(&b);
            chain.solve(rhs);
            // Backward-error check, with one step of iterative refinement
            // when the first solve misses it.
            let mut r = self.residual(&b, rhs);
            if self.backward_error(&b, rhs, &r) <= BACKWARD_TOLERANCE {
                return Ok(());
            }
            chain.solve(&mut r);
            rhs.iter_mut().zip(&r).for_each(|(x, d)| *x += d);
            let r = self.residual(&b, rhs);
            if self.backward_error(&b, rhs, &r) <= BACKWARD_TOLERANCE {
                return Ok(());
            }
            // Deflate the worst chain block and try again.
            let moved = chain.worst_pivot_neighbourhood(2);
            let structure = self.structure.as_ref().unwrap().with_border(&moved);
            let mut deflated = ChainSolver::new(&self.pattern, &structure, &self.ignored);
            let vals = self.column_values();
            match deflated.as_mut().map(|c| c.factor(&vals, false)) {
                Some(Ok(())) => {
                    self.chain = deflated;
                    self.structure = Some(structure);
                }
                _ => self.use_general = true,
            }
        }
        rhs.copy_from_slice(&b);
        if !self.use_general {
            self.factor_general()?;
        }
        self.general.as_mut().unwrap().solve(rhs)
    }

    fn residual(&self, b: &[f64], x: &[f64]) -> Vec<f64> {
        let mut r = vec![0.0; b.len()];
        self.rows.residual(&self.by_rows, b, x, &mut r);
        r
    }

    /// ‖r‖∞ / (‖A‖∞ ‖x‖∞ + ‖b‖∞).
    fn backward_error(&self, b: &[f64], x: &[f64], r: &[f64]) -> f64 {
        let inf = |v: &[f64]| abs_max(std::iter::once(v));
        let rn = inf(r);
        if !rn.is_finite() {
            return f64::INFINITY;
        }
        rn / (self.norm * inf(x) + inf(b)).max(f64::MIN_POSITIVE)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    #[test]
    fn a_non_finite_entry_is_refused_and_the_next_factorisation_works() {
        let pattern = Pattern::new(2, [(0, 1), (1, 0)]);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut kkt = KktSolver::new(&pattern, None);
            let mut vals = vec![1.0; pattern.nnz()];
            vals[1] = bad;
            assert!(matches!(kkt.factor(&vals), Err(LinearError::Backend(_))), "{bad} accepted");
            vals[1] = 0.5;
            assert!(kkt.factor(&vals).is_ok());
        }
    }

    #[test]
    fn solves_saddle_point_system_with_zero_diagonal() {
        // [[2, 1, 1], [1, 3, 1], [1, 1, 0]] x = b: indefinite, zero pivot without pivoting.
        let pattern = Pattern::new(3, [(0, 1), (1, 0), (0, 2), (2, 0), (1, 2), (2, 1)]);
        let mut vals = vec![0.0; pattern.nnz()];
        let a = [[2.0, 1.0, 1.0], [1.0, 3.0, 1.0], [1.0, 1.0, 0.0]];
        for (i, j, k) in pattern.entries() {
            vals[k] = a[i][j];
        }
        let mut lu = SparseLu::new(&pattern).unwrap();
        lu.factor(&vals).unwrap();
        let x = [1.0, -2.0, 0.5];
        let mut b = vec![0.0; 3];
        pattern.mul_add(&vals, &x, &mut b);
        lu.solve(&mut b).unwrap();
        for i in 0..3 {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn bordered_pattern_keeps_old_entries() {
        let pattern = Pattern::new(3, [(0, 1), (1, 0)]);
        let (big, map) = pattern.bordered();
        assert_eq!(big.dim(), 4);
        for (i, j, k) in pattern.entries() {
            assert_eq!(big.slot(i, j), map[k]);
        }
        for j in 0..4 {
            big.slot(3, j);
            big.slot(j, 3);
        }
    }

    /// A random-ish matrix with the chains + border structure, zero
    /// diagonal in the border (a saddle point); chain row i couples to the
    /// border when i is a multiple of `every` (1: a dense A_cB).
    pub(super) fn structured(chains: &[usize], nb: usize, seed: u64, every: usize) -> (Pattern, Vec<f64>, Structure) {
        let mut rng = seed;
        let mut next = || {
            rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((rng >> 33) as f64 / (1u64 << 31) as f64) - 0.5
        };
        let mut ranges = Vec::new();
        let mut start = 0;
        for &c in chains {
            ranges.push(start..start + c);
            start += c;
        }
        let n = start + nb;
        let mut entries = Vec::new();
        for r in &ranges {
            for i in r.clone() {
                for j in r.clone() {
                    if i.abs_diff(j) <= 3 {
                        entries.push((i, j));
                    }
                }
                if i % every == 0 {
                    for b in start..n {
                        entries.push((i, b));
                        entries.push((b, i));
                    }
                }
            }
        }
        for i in start..n {
            for j in start..n {
                if i != j {
                    entries.push((i, j));
                }
            }
        }
        let pattern = Pattern::new(n, entries);
        let mut vals = vec![0.0; pattern.nnz()];
        for (i, j, k) in pattern.entries() {
            vals[k] = if i == j && i < start {
                4.0 * (i % 3) as f64 - 3.0
            } else if i == j {
                0.0
            } else {
                next()
            };
        }
        (pattern, vals, Structure::from_ranges(n, &ranges, 3))
    }

    /// A KKT solver for `structure`, factored by block elimination (asserted).
    fn block_factored(pattern: &Pattern, structure: &Structure, vals: &[f64]) -> KktSolver {
        let mut kkt = KktSolver::new(pattern, Some(structure));
        assert!(kkt.is_structured());
        kkt.factor(vals).unwrap();
        assert!(!kkt.use_general, "block factorisation failed");
        kkt
    }

    /// Max-norm error of the block elimination alone on A x = b, with b = A x
    /// for `x`; returns it and b.
    fn block_solve_error(kkt: &KktSolver, pattern: &Pattern, vals: &[f64], x: &[f64]) -> (f64, Vec<f64>) {
        let mut b = vec![0.0; x.len()];
        pattern.mul_add(vals, x, &mut b);
        let mut direct = b.clone();
        kkt.chain.as_ref().unwrap().solve(&mut direct);
        (direct.iter().zip(x).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max), b)
    }

    #[test]
    fn weighted_dots_in_groups_give_the_bits_of_one_sum_after_the_other() {
        let n = 61;
        let cols: Vec<Vec<f64>> =
            (0..7).map(|c| (0..n).map(|i| ((i * 13 + c * 7) as f64 * 0.37).sin()).collect()).collect();
        let d: Vec<f64> = (0..n).map(|i| 1.0 / (1.0 + i as f64)).collect();
        // Starts in every order, one past the end, some equal.
        let starts = [0, 60, 3, 3, 61, 17, 0, 59, 40];
        let terms: Vec<(&[f64], &[f64], usize)> =
            starts.iter().enumerate().map(|(u, &f)| (&cols[u % 7][..], &cols[(u * 3 + 1) % 7][..], f)).collect();
        for m in 0..=terms.len() {
            let got = weighted_dots(&terms[..m], &d);
            for (u, &(a, b, from)) in terms[..m].iter().enumerate() {
                let f = from.min(n);
                let one: f64 = a[f..n].iter().zip(&b[f..n]).zip(&d[f..]).map(|((a, b), d)| a * b * d).sum();
                assert_eq!(got[u].to_bits(), one.to_bits(), "{m} terms, term {u}");
            }
        }
    }

    #[test]
    fn chains_factored_and_substituted_in_lockstep_give_the_bits_of_one_after_the_other() {
        // Symmetric bands of half-bandwidth 3 and different lengths (one
        // shorter than the band), indefinite, one with a zero pivot.
        let band = |n: usize, singular: bool| {
            let mut lu = BandLu::new(n, 3, 3);
            for i in 0..n {
                for j in i.saturating_sub(3)..(i + 4).min(n) {
                    let k = lu.at(i, j);
                    lu.ab[k] = if i == j { 4.0 - 3.0 * (i % 3) as f64 } else { 0.3 / (1 + i + j) as f64 - 0.2 };
                }
            }
            if singular {
                let k = lu.at(0, 0);
                lu.ab[k] = 0.0;
            }
            lu
        };
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut one: Vec<BandLu> = [(40, false), (2, false), (57, false), (9, true)].map(|(n, s)| band(n, s)).into();
        let mut lus = one.clone();
        let alone: Vec<_> = one.iter_mut().map(|lu| lu.factor_ldl()).collect();
        let together = factor_ldl_lockstep(&mut lus.iter_mut().collect::<Vec<_>>());
        assert_eq!(together, alone);
        assert_eq!(alone[3], None, "the zero pivot");
        for (a, b) in lus.iter().zip(&one).take(3) {
            assert!(a.ldl && b.ldl);
            assert_eq!((bits(&a.ab), bits(&a.inv_diag)), (bits(&b.ab), bits(&b.inv_diag)), "n = {}", a.n);
        }
        assert!(!lus[3].ldl);
        lus.pop();
        let rhs = |lu: &BandLu| (0..lu.n).map(|i| (i as f64 * 0.71 + lu.n as f64).sin()).collect::<Vec<f64>>();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut ys: Vec<Vec<f64>> = lus.iter().map(rhs).collect();
        let mut batch: Vec<(&BandLu, &mut [f64], usize)> =
            lus.iter().zip(ys.iter_mut()).map(|(l, y)| (l, &mut y[..], 0)).collect();
        forward_ldl_lockstep(&mut batch);
        for (lu, y, _) in &batch {
            let mut one = rhs(lu);
            lu.forward_ldl(&mut one, 0);
            assert_eq!(bits(y), bits(&one), "forward, n = {}", lu.n);
        }
        backward_ldl_lockstep(&mut batch);
        for (lu, y, _) in &batch {
            let mut one = rhs(lu);
            lu.forward_ldl(&mut one, 0);
            lu.backward_ldl(&mut one);
            assert_eq!(bits(y), bits(&one), "backward, n = {}", lu.n);
        }
    }

    #[test]
    fn a_fourth_chain_factored_on_the_helper_gives_the_bits_of_each_chain_alone() {
        // Three chains and a contact chain: Γ1's and Γ3's in lockstep here,
        // Γ2's and the fourth on the helper thread.
        let (pattern, mut vals, structure) = structured(&[40, 31, 55, 23], 5, 11, 1);
        // Symmetric (L D Lᵀ in the chains, the lockstep pair).
        for (i, j, k) in pattern.entries().collect::<Vec<_>>() {
            if i < j {
                vals[k] = vals[pattern.slot(j, i)];
            }
        }
        let kkt = block_factored(&pattern, &structure, &vals);
        let chain = kkt.chain.as_ref().unwrap();
        assert_eq!(chain.blocks.len(), 4);
        assert!(chain.blocks.iter().all(|b| b.symmetric && b.lu.ldl));
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let fresh = ChainSolver::new(&pattern, &structure, &[]).unwrap();
        for (b, mut alone) in chain.blocks.iter().zip(fresh.blocks) {
            alone.factor(&vals, chain.border.len()).unwrap();
            assert_eq!(
                (bits(&b.lu.ab), bits(&b.lu.inv_diag), bits(&b.w)),
                (bits(&alone.lu.ab), bits(&alone.lu.inv_diag), bits(&alone.w))
            );
            let update = |b: &Block| b.update.iter().map(|&(p, v)| (p, v.to_bits())).collect::<Vec<_>>();
            assert_eq!(update(b), update(&alone));
        }
        let x: Vec<f64> = (0..pattern.dim()).map(|i| (i as f64 * 0.37).cos()).collect();
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "block elimination error {err}");
    }

    #[test]
    fn block_elimination_matches_sparse_lu() {
        let (pattern, vals, structure) = structured(&[40, 31, 55], 5, 7, 1);
        let mut kkt = block_factored(&pattern, &structure, &vals);
        // The band LU alone against a dense reference.
        let mut band = BandLu::new(6, 2, 1);
        let dense = |i: usize, j: usize| {
            if i.abs_diff(j) <= 2 && j <= i + 1 { ((i * 7 + j * 3) % 5) as f64 - 1.5 } else { 0.0 }
        };
        for i in 0..6 {
            for j in 0..6 {
                if dense(i, j) != 0.0 {
                    let k = band.at(i, j);
                    band.ab[k] = dense(i, j);
                }
            }
        }
        band.factor().unwrap();
        let xs = [1.0, -2.0, 0.5, 3.0, -1.0, 2.0];
        let mut bs: Vec<f64> = (0..6).map(|i| (0..6).map(|j| dense(i, j) * xs[j]).sum()).collect();
        band.solve(&mut bs);
        for i in 0..6 {
            assert!((bs[i] - xs[i]).abs() < 1e-12, "band LU x[{i}] = {} vs {}", bs[i], xs[i]);
        }
        let x: Vec<f64> = (0..pattern.dim()).map(|i| (i as f64 * 0.37).sin()).collect();
        let (err, mut b) = block_solve_error(&kkt, &pattern, &vals, &x);
        kkt.solve(&mut b).unwrap();
        assert!(err < 1e-10, "block elimination error {err}");
        assert!(!kkt.use_general, "the block elimination should have been accepted");
        for i in 0..x.len() {
            assert!((b[i] - x[i]).abs() < 1e-10, "x[{i}] = {} vs {}", b[i], x[i]);
        }
    }

    #[test]
    fn symmetric_chains_are_factored_by_ldlt_and_count_the_negative_eigenvalues() {
        // A symmetric indefinite matrix of the KKT shape (three chains, a
        // border of 5 coupled to every chain row): the chains must be
        // factored by L D Lᵀ, solve to round-off, and the negative
        // eigenvalues counted over the block elimination must equal a dense
        // eigenvalue count; an unsymmetric entry sends the chain to LU, and
        // the count is then unknown.
        let (pattern, mut vals, structure) = structured(&[40, 31, 55], 5, 7, 1);
        let n = pattern.dim();
        let chain_rows = n - 5;
        let value = |i: usize, j: usize| {
            let (a, b) = (i.min(j), i.max(j));
            let hash = ((a * 7919 + b * 104729) % 1000) as f64 / 1000.0 - 0.5;
            match (a == b, a < chain_rows) {
                (true, true) => [6.0, -5.0, 7.0, -6.5, 5.5][a % 5] + hash,
                (true, false) => 2.0 * hash,
                _ => 0.5 * hash,
            }
        };
        for (i, j, k) in pattern.entries() {
            vals[k] = value(i, j);
        }
        let mut kkt = KktSolver::new(&pattern, Some(&structure));
        let negative = kkt.negative_eigenvalues(&vals).unwrap();
        assert!(kkt.chain.as_ref().unwrap().blocks.iter().all(|b| b.lu.ldl), "symmetric chains must use L D Lᵀ");
        let dense = nalgebra::DMatrix::from_fn(n, n, |i, j| {
            pattern.entries().find(|&(a, b, _)| a == i && b == j).map_or(0.0, |(_, _, k)| vals[k])
        });
        let exact = dense.symmetric_eigenvalues().iter().filter(|v| **v < 0.0).count();
        assert_eq!(negative, Some(exact));
        assert!(exact > 40, "the test matrix must be strongly indefinite ({exact} negative)");
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "L D Lᵀ block elimination error {err}");
        let (_, _, k) = pattern.entries().find(|&(i, j, _)| i == 1 && j == 2).unwrap();
        vals[k] += 1e-3;
        assert_eq!(kkt.negative_eigenvalues(&vals).unwrap(), None, "an unsymmetric chain cannot tell its inertia");
        assert!(!kkt.chain.as_ref().unwrap().blocks[0].lu.ldl);
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "LU fallback error {err}");
    }

    #[test]
    fn symmetric_couplings_are_eliminated_through_w_and_others_through_x() {
        // Three chains and a border of four: column 0 coupled to every chain
        // row (a pressure), columns 1–3 only to each chain's last rows (the
        // triple line, contact neighbours). Symmetric values take the
        // W = L⁻¹ A_cB elimination from each column's first row; an
        // unsymmetric coupling the X = A_cc⁻¹ A_cB one; both solve to
        // round-off.
        let (lens, nb) = ([40usize, 31, 55], 4);
        let starts = [0, 40, 71];
        let n = 126 + nb;
        let mut entries = Vec::new();
        for (c, &len) in lens.iter().enumerate() {
            for i in starts[c]..starts[c] + len {
                for j in starts[c]..starts[c] + len {
                    if i.abs_diff(j) <= 3 {
                        entries.push((i, j));
                    }
                }
                let tail = i + 6 >= starts[c] + len;
                for b in 126..n {
                    if b == 126 || tail {
                        entries.extend([(i, b), (b, i)]);
                    }
                }
            }
        }
        for i in 126..n {
            for j in 126..n {
                entries.push((i, j));
            }
        }
        let pattern = Pattern::new(n, entries);
        let value = |i: usize, j: usize| {
            let (a, b) = (i.min(j), i.max(j));
            let hash = ((a * 7919 + b * 104729) % 1000) as f64 / 1000.0 - 0.5;
            if a == b && a < 126 { [6.0, -5.0, 7.0, -6.5, 5.5][a % 5] + hash } else { 0.5 * hash }
        };
        let mut vals: Vec<f64> = pattern.entries().map(|(i, j, _)| value(i, j)).collect();
        let ranges: Vec<_> = (0..3).map(|c| starts[c]..starts[c] + lens[c]).collect();
        let structure = Structure::from_ranges(n, &ranges, 3);
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let kkt = block_factored(&pattern, &structure, &vals);
        let chain = kkt.chain.as_ref().unwrap();
        assert!(chain.blocks.iter().all(|b| b.symmetric));
        assert!(chain.blocks.iter().zip(&lens).all(|(b, &len)| b.first.iter().filter(|&&r| r + 6 == len).count() == 3));
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "symmetric elimination error {err}");
        // A_Bc ≠ A_cBᵀ in chain 1 only.
        let (_, _, k) = pattern.entries().find(|&(i, j, _)| i == 127 && j == 70).unwrap();
        vals[k] += 1e-3;
        let kkt = block_factored(&pattern, &structure, &vals);
        assert_eq!(
            kkt.chain.as_ref().unwrap().blocks.iter().map(|b| b.symmetric).collect::<Vec<_>>(),
            [true, false, true]
        );
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "mixed elimination error {err}");
    }

    #[test]
    fn a_plain_factorisation_uses_ldlt_and_falls_back_to_pivoted_lu_at_a_zero_pivot() {
        // Newton's factorisations (no inertia asked) take L D Lᵀ for
        // symmetric chains; a zero leading diagonal entry, which L D Lᵀ
        // cannot pivot around, must send that chain to pivoted LU with the
        // same solution.
        let (pattern, mut vals, structure) = structured(&[40, 31, 55], 5, 7, 1);
        let n = pattern.dim();
        let value = |i: usize, j: usize| {
            let (a, b) = (i.min(j), i.max(j));
            let hash = ((a * 7919 + b * 104729) % 1000) as f64 / 1000.0 - 0.5;
            if a == b { [6.0, -5.0, 7.0, -6.5, 5.5][a % 5] + hash } else { 0.5 * hash }
        };
        for (i, j, k) in pattern.entries() {
            vals[k] = value(i, j);
        }
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut kkt = KktSolver::new(&pattern, Some(&structure));
        kkt.factor(&vals).unwrap();
        assert!(kkt.chain.as_ref().unwrap().blocks.iter().all(|b| b.lu.ldl), "symmetric chains must use L D Lᵀ");
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "L D Lᵀ block elimination error {err}");
        let first = structure.chains[0][0];
        let (_, _, k) = pattern.entries().find(|&(i, j, _)| i == first && j == first).unwrap();
        vals[k] = 0.0;
        kkt.factor(&vals).unwrap();
        let b = &kkt.chain.as_ref().unwrap().blocks;
        assert!(!b[0].lu.ldl && b[1].lu.ldl && b[2].lu.ldl, "only the chain with the zero pivot leaves L D Lᵀ");
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "pivoted LU fallback error {err}");
    }

    #[test]
    fn large_sparse_border_is_solved_by_the_blocked_schur_complement() {
        // A contact-sized border (40 ≥ BLOCKED_BORDER dofs) that only every
        // fifth chain row touches: the sparse A_Bc update and faer's LU of
        // the Schur complement must reproduce x to round-off.
        let (pattern, vals, structure) = structured(&[120, 90, 75], 40, 3, 5);
        let kkt = block_factored(&pattern, &structure, &vals);
        assert!(kkt.chain.as_ref().unwrap().schur_lu.is_some(), "the blocked LU must be used for a border of 40");
        let x: Vec<f64> = (0..pattern.dim()).map(|i| (i as f64 * 0.61).cos()).collect();
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "block elimination error {err}");
    }

    /// Pattern of two chains of `na` and `nb` unknowns (half-bandwidth 3),
    /// the symmetric `couplings` between them, and `nborder` border
    /// unknowns coupled to everything.
    fn two_chains_and_border(
        na: usize,
        nb: usize,
        nborder: usize,
        couplings: impl IntoIterator<Item = (usize, usize)>,
    ) -> Pattern {
        let n = na + nb + nborder;
        let mut entries = Vec::new();
        for (lo, hi) in [(0, na), (na, na + nb)] {
            for i in lo..hi {
                for j in lo..hi {
                    if i.abs_diff(j) <= 3 {
                        entries.push((i, j));
                    }
                }
            }
        }
        for (a, b) in couplings {
            entries.extend([(a, b), (b, a)]);
        }
        for b in na + nb..n {
            for i in 0..n {
                entries.extend([(i, b), (b, i)]);
            }
        }
        Pattern::new(n, entries)
    }

    #[test]
    fn contact_couplings_become_a_banded_chain() {
        // Two chains whose ends face each other (node 20 + k of A couples to
        // node 59 − k' of B for |k − k'| ≤ 2, as two pressed arms), and a
        // border of 3 coupled to everything: the facing nodes become a
        // third chain in reverse Cuthill–McKee order with a narrow band,
        // their neighbours join the border, and the block elimination
        // solves to round-off.
        let (na, nb, nborder): (usize, usize, usize) = (30, 30, 3);
        let n = na + nb + nborder;
        let arms =
            (0..10usize).flat_map(|k| (0..10usize).filter(move |kk| k.abs_diff(*kk) <= 2).map(move |kk| (k, kk)));
        let pattern = two_chains_and_border(na, nb, nborder, arms.map(|(k, kk)| (20 + k, na + nb - 1 - kk)));
        let base = Structure::from_ranges(n, &[0..na, na..na + nb], 3);
        assert!(ChainSolver::new(&pattern, &base, &[]).is_none(), "the cross couplings break the two-chain structure");
        let facing: Vec<usize> = (20..30).chain(50..60).collect();
        let structure = base.with_chain(&pattern, &facing, 10).expect("a narrow band");
        assert_eq!(structure.chains.len(), 3);
        let band = structure.bandwidths[2];
        println!("facing arms: {} dofs, RCM half-bandwidth {band}", structure.chains[2].len());
        assert!(band <= 6, "reverse Cuthill–McKee bandwidth {band} of two facing arms");
        assert!(structure.border.contains(&19) && structure.border.contains(&49), "neighbours join the border");
        assert!(base.with_chain(&pattern, &facing, band - 1).is_none(), "too wide a band is refused");
        let mut vals = vec![0.0; pattern.nnz()];
        for (i, j, k) in pattern.entries() {
            vals[k] = if i == j && i < na + nb {
                8.0
            } else if i == j {
                0.0
            } else {
                ((i * 13 + j * 7) % 11) as f64 / 11.0 - 0.5
            };
        }
        let kkt = block_factored(&pattern, &structure, &vals);
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.43).sin()).collect();
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "block elimination error {err}");
    }

    /// Two chains of 20 whose ends may couple (node 8 + k of the first to
    /// node 39 − k' of the second for all k, k' < 12: contact candidates)
    /// and a border of 2, with an adaptive structure.
    fn candidate_pairs() -> (Pattern, Structure) {
        let (na, nb, nborder): (usize, usize, usize) = (20, 20, 2);
        let pair = |k: usize, kk: usize| (8 + k, na + nb - 1 - kk);
        let pattern = two_chains_and_border(na, nb, nborder, (0..12).flat_map(|k| (0..12).map(move |kk| pair(k, kk))));
        let mut structure = Structure::from_ranges(na + nb + nborder, &[0..na, na..na + nb], 3);
        structure.adaptive = true;
        (pattern, structure)
    }

    #[test]
    fn an_adaptive_structure_chains_only_the_nonzero_optional_couplings() {
        // Two chains whose ends may couple (node 8 + k of A to node 39 − k'
        // of B for all k, k' < 12: the candidate pairs), of which only those
        // with 6 ≤ k, k' and |k − k'| ≤ 1 are nonzero (the pairs within d̂,
        // nodes 14–19 and 28–33), and a border of 2.
        let (pattern, structure) = candidate_pairs();
        let (na, nb, n) = (20, 20, pattern.dim());
        let pair = |k: usize, kk: usize| (8 + k, na + nb - 1 - kk);
        let value = |i: usize, j: usize| {
            let (a, b) = (i.min(j), i.max(j));
            let optional = a < na && b >= na && b < na + nb;
            let within = a >= 14 && b <= 33 && (a - 8).abs_diff(na + nb - 1 - b) <= 1;
            if i == j && i < na + nb {
                8.0
            } else if i == j || (optional && !within) {
                0.0
            } else {
                ((a * 13 + b * 7) % 11) as f64 / 11.0 - 0.5
            }
        };
        let mut vals = vec![0.0; pattern.nnz()];
        for (i, j, k) in pattern.entries() {
            vals[k] = value(i, j);
        }
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.43).sin()).collect();
        let mut kkt = KktSolver::new(&pattern, Some(&structure));
        kkt.factor(&vals).unwrap();
        assert!(kkt.is_structured(), "the zero couplings are skipped, not a reason for the general LU");
        let chains = |kkt: &KktSolver| kkt.structure.as_ref().unwrap().chains.clone();
        let mut contact = chains(&kkt)[2].clone();
        contact.sort_unstable();
        assert_eq!(contact, (14..20).chain(28..34).collect::<Vec<_>>(), "the unknowns of the nonzero couplings only");
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "block elimination error {err}");
        // A pair far from the others comes within d̂: its coupling is no
        // longer zero, and the solver rebuilds around it instead of ignoring
        // it (a coupling among the border the contact chain's neighbours
        // joined would need no rebuild).
        let (a, b) = pair(0, 0);
        vals[pattern.slot(a, b)] = 0.3;
        vals[pattern.slot(b, a)] = 0.3;
        kkt.factor(&vals).unwrap();
        let mut contact = chains(&kkt)[2].clone();
        contact.sort_unstable();
        assert_eq!(contact, [8].into_iter().chain(14..20).chain(28..34).chain([39]).collect::<Vec<_>>());
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "block elimination error after the rebuild {err}");
    }

    #[test]
    fn a_contact_chain_without_l_d_lt_counts_its_inertia_in_the_border() {
        // The couplings of the adaptive test above, symmetric, with zero
        // diagonals on the pairs' unknowns (a pressed pair's unknowns held
        // only by the barrier's couplings): the contact chain's first pivot
        // is zero, L D Lᵀ in its order fails and pivoted LU factors it, so
        // the block elimination cannot tell the inertia; counted with those
        // unknowns in the dense border it must equal a dense eigenvalue
        // count, and the solver must still solve with its usual structure.
        let (pattern, structure) = candidate_pairs();
        let (na, nb, n) = (20, 20, pattern.dim());
        let pressed = |i: usize| (14..20).contains(&i) || (28..34).contains(&i);
        let value = |i: usize, j: usize| {
            let (a, b) = (i.min(j), i.max(j));
            let optional = a < na && b >= na && b < na + nb;
            let within = pressed(a) && pressed(b) && (a - 8).abs_diff(na + nb - 1 - b) <= 1;
            if i == j && pressed(i) {
                0.0
            } else if i == j && i < na + nb {
                8.0
            } else if i == j || (optional && !within) {
                0.0
            } else {
                ((a * 13 + b * 7) % 11) as f64 / 11.0 - 0.45
            }
        };
        let mut vals = vec![0.0; pattern.nnz()];
        for (i, j, k) in pattern.entries() {
            vals[k] = value(i, j);
        }
        let mut kkt = KktSolver::new(&pattern, Some(&structure));
        kkt.factor(&vals).unwrap();
        let chains = kkt.structure.as_ref().unwrap().chains.len();
        assert_eq!(chains, 3, "the pairs' unknowns must form a contact chain");
        assert!(!kkt.chain.as_ref().unwrap().blocks[2].lu.ldl, "the contact chain's L D Lᵀ must fail in its order");
        let dense = nalgebra::DMatrix::from_fn(n, n, |i, j| {
            pattern.entries().find(|&(a, b, _)| a == i && b == j).map_or(0.0, |(_, _, k)| vals[k])
        });
        let exact = dense.symmetric_eigenvalues().iter().filter(|v| **v < 0.0).count();
        assert!(exact > 0, "the test matrix must be indefinite");
        assert_eq!(kkt.negative_eigenvalues(&vals).unwrap(), Some(exact));
        assert_eq!(kkt.structure.as_ref().unwrap().chains.len(), chains, "the usual structure must be back");
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.43).sin()).collect();
        let (err, _) = block_solve_error(&kkt, &pattern, &vals, &x);
        assert!(err < 1e-10, "block elimination error after the count {err}");
    }

    #[test]
    fn abs_max_is_the_largest_magnitude_and_keeps_a_nan() {
        let v: Vec<f64> = (0..23).map(|i| ((i * 7919) % 23) as f64 - 11.5).collect();
        let plain = v.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        for width in [1, 3, 4, 7, 23] {
            assert_eq!(abs_max(v.chunks(width)), plain);
        }
        assert_eq!(abs_max(std::iter::empty()), 0.0);
        assert_eq!(abs_max([-0.0, -0.0].chunks(1)).to_bits(), 0, "the magnitude of −0 is +0");
        assert_eq!(abs_max([1e-300, -5e-324, 2.0, -3.5e300].chunks(2)), 3.5e300);
        for bad in [f64::INFINITY, f64::NEG_INFINITY] {
            let mut w = v.clone();
            w[9] = bad;
            assert_eq!(abs_max(w.chunks(4)), f64::INFINITY);
        }
        for at in [0, 5, 22] {
            let mut w = v.clone();
            w[at] = f64::NAN;
            w[(at + 3) % 23] = f64::NEG_INFINITY;
            assert!(abs_max(w.chunks(4)).is_nan(), "NaN at {at} lost (or below an infinity)");
            w[at] = -f64::NAN;
            assert!(abs_max(w.chunks(4)).is_nan(), "negative NaN at {at} lost");
        }
    }

    #[test]
    fn the_residual_by_rows_is_bitwise_the_product_by_columns() {
        // A chain with dense border rows and columns (as the multipliers'),
        // through the factorisation that copies the values in row order.
        let n: usize = 300;
        let entries = (0..n).flat_map(|i| {
            let band = (i.saturating_sub(3)..(i + 4).min(n)).map(move |j| (i, j));
            band.chain([(i, n - 1), (n - 1, i), (i, n - 2), (n - 2, i)])
        });
        let pattern = Pattern::new(n, entries);
        let vals: Vec<f64> = (0..pattern.nnz()).map(|k| ((k * 7919 % 1009) as f64 - 504.5) * 1.1e-3).collect();
        let x: Vec<f64> = (0..n).map(|i| ((i * 31 % 97) as f64 - 48.0) / 7.0).collect();
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let mut ax = vec![0.0; n];
        pattern.mul_add(&vals, &x, &mut ax);
        let expected: Vec<u64> = b.iter().zip(&ax).map(|(b, ax)| (b - ax).to_bits()).collect();
        let mut kkt = KktSolver::new(&pattern, None);
        kkt.factor(&vals).unwrap();
        assert_eq!(kkt.column_values(), vals);
        let r = kkt.residual(&b, &x);
        assert_eq!(r.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), expected);
    }

    #[test]
    fn dense_lu_solves_with_interchanges() {
        let n = 4;
        let m = [[0.0, 1.0, 2.0, 1.0], [3.0, 0.0, -1.0, 0.5], [0.5, -2.0, 0.0, 4.0], [1.0, 1.0, 1.0, 0.0]];
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i + j * n] = m[i][j];
            }
        }
        let mut piv = vec![0; n];
        dense_lu(&mut a, &mut piv, n).unwrap();
        let x = [1.0, 2.0, 3.0, -1.0];
        let mut b: Vec<f64> = (0..n).map(|i| (0..n).map(|j| m[i][j] * x[j]).sum()).collect();
        dense_solve(&a, &piv, n, &mut b);
        for i in 0..n {
            assert!((b[i] - x[i]).abs() < 1e-14);
        }
    }

    #[test]
    fn singular_chain_block_falls_back_to_sparse_lu() {
        // Chain 0's block is singular (a zero row inside the band) while the
        // whole matrix is regular through its border coupling.
        let (pattern, mut vals, structure) = structured(&[6, 8], 3, 11, 1);
        for (i, j, k) in pattern.entries() {
            if i == 2 && j < 6 {
                vals[k] = 0.0;
            }
            if j == 2 && i < 6 {
                vals[k] = 0.0;
            }
        }
        let mut kkt = KktSolver::new(&pattern, Some(&structure));
        kkt.factor(&vals).unwrap();
        let x: Vec<f64> = (0..pattern.dim()).map(|i| 1.0 + i as f64).collect();
        let mut b = vec![0.0; x.len()];
        pattern.mul_add(&vals, &x, &mut b);
        kkt.solve(&mut b).unwrap();
        assert!(
            kkt.use_general || kkt.structure.as_ref().unwrap().border.len() > 3,
            "singular block neither deflated nor replaced"
        );
        for i in 0..x.len() {
            assert!((b[i] - x[i]).abs() < 1e-9, "x[{i}] = {} vs {}", b[i], x[i]);
        }
    }
}

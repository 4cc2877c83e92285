//! Contact bookkeeping for the non-penetration barrier of
//! [`crate::energy::contact`]: candidate node–segment pairs (a sort-and-sweep
//! over node and segment bounding boxes, the sort by buckets: O(N) for boxes
//! spread along the curves, not all pairs), the step
//! limit of the line search ([`step_bounds`]: a broad phase of the step's
//! swept boxes, narrowed to the nodes that can have moved far enough since
//! the lists were made, continuous collision detection over the candidates it
//! finds, the bound that keeps every watched pair and every pair outside
//! the lists beyond d̂), and the contact report of a converged state.

use crate::energy::contact::{Barrier, time_of_impact};
use crate::geometry::{CURVE_NAMES, Point, Shape};

/// A node (curve, index) facing a segment (curve, index of its first node).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Pair {
    /// The node.
    pub node: (usize, usize),
    /// The segment.
    pub segment: (usize, usize),
}

impl Pair {
    /// The node p and the segment's end points a, b in `shape`.
    pub fn points(&self, shape: &Shape) -> [Point; 3] {
        let (c, i) = self.segment;
        [shape.curves[self.node.0][self.node.1], shape.curves[c][i], shape.curves[c][i + 1]]
    }

    /// ∞-norm distance from the node to the segment's bounding box in
    /// `shape`: a lower bound of [`Pair::distance`] without a square root.
    pub fn box_gap(&self, shape: &Shape) -> f64 {
        let [p, a, b] = self.points(shape);
        // Plain comparisons, not f64::min/max: the coordinates are finite
        // (checked before any evaluation) and this runs over every watched
        // pair at every evaluation, where NaN handling doubled its cost.
        let gap = |x: f64, u: f64, v: f64| {
            let (lo, hi) = (if u < v { u } else { v }, if u < v { v } else { u });
            let g = if lo - x > x - hi { lo - x } else { x - hi };
            if g > 0.0 { g } else { 0.0 }
        };
        let (gr, gz) = (gap(p.r, a.r, b.r), gap(p.z, a.z, b.z));
        if gr > gz { gr } else { gz }
    }

    /// Distance from the node to the segment in `shape`.
    pub fn distance(&self, shape: &Shape) -> f64 {
        let [p, a, b] = self.points(shape);
        crate::energy::contact::point_segment(p, a, b).0
    }
}

/// Whether node `(c, i)` is the triple-line point (the last node of any curve).
fn is_triple(shape: &Shape, (c, i): (usize, usize)) -> bool {
    i + 1 == shape.curves[c].len()
}

/// Whether the node is an end point of the segment (shared nodes, the
/// triple line included).
fn shares_node(shape: &Shape, node: (usize, usize), seg: (usize, usize)) -> bool {
    let last = |c: usize| shape.curves[c].len() - 2;
    if node.0 == seg.0 && (node.1 == seg.1 || node.1 == seg.1 + 1) {
        return true;
    }
    // The triple line ends the last segment of every curve.
    is_triple(shape, node) && seg.1 == last(seg.0)
}

/// Pairs whose node lies within `radius` of the segment's bounding box (the
/// triple-line point taken once, as the last node of Γ1), split in two:
/// barrier candidates, and pairs on one curve that are close only through
/// the curve's own arc — the node no closer to the segment than 0.9 × the
/// arc length between them and than `near` (neighbours along a smooth
/// curve) — which only a fold can bring into contact; those are watched
/// (collision check and step bound) but kept out of the barrier and the
/// pattern until a fold brings them closer.
pub fn candidates(shape: &Shape, radius: f64, near: f64) -> (Vec<Pair>, Vec<Pair>) {
    let arc: Vec<Vec<f64>> = shape
        .curves
        .iter()
        .map(|pts| {
            let mut s = vec![0.0];
            for w in pts.windows(2) {
                s.push(s.last().unwrap() + w[0].distance(w[1]));
            }
            s
        })
        .collect();
    let folded = |pair: &Pair| {
        let (node, seg) = (pair.node, pair.segment);
        let c = node.0;
        let along = (arc[c][node.1] - arc[c][seg.1]).abs().min((arc[c][node.1] - arc[c][seg.1 + 1]).abs());
        let d = pair.distance(shape);
        d < 0.9 * along || d < near
    };
    let near = sorted_pairs(near_pairs(shape, None, radius, None), shape);
    near.into_iter().partition(|p| p.node.0 != p.segment.0 || folded(p))
}

/// Distinct `pairs` in order: a counting sort by node, then each node's few
/// pairs by segment (a comparison sort of the ≈ 4000 pairs of a refresh
/// was a tenth of it).
fn sorted_pairs(pairs: Vec<Pair>, shape: &Shape) -> Vec<Pair> {
    let offset = [0, shape.curves[0].len(), shape.curves[0].len() + shape.curves[1].len()];
    let flat = |p: &Pair| offset[p.node.0] + p.node.1;
    let mut start = vec![0usize; offset[2] + shape.curves[2].len() + 1];
    for p in &pairs {
        start[flat(p) + 1] += 1;
    }
    for k in 1..start.len() {
        start[k] += start[k - 1];
    }
    let mut next = start.clone();
    let mut out = pairs.clone();
    for p in pairs {
        let k = &mut next[flat(&p)];
        out[*k] = p;
        *k += 1;
    }
    for w in start.windows(2) {
        out[w[0]..w[1]].sort_unstable_by_key(|p| p.segment);
    }
    out
}

/// Pairs (no shared node) whose node comes within `radius` of the
/// bounding box of the segment: boxes of the positions at `shape` and, when
/// `dx` is given, at `shape` + `dx` too (the boxes swept along a step). A
/// sort-and-sweep in r (the drops are wider than high) over the node and
/// segment boxes; the pairs in no particular order (every caller takes a
/// minimum over them, tests membership, or sorts them). With `keep`, only
/// the pairs of the nodes it marks and of the segments with a marked end.
fn near_pairs(shape: &Shape, dx: Option<&Shape>, radius: f64, keep: Option<&[Vec<bool>; 3]>) -> Vec<Pair> {
    #[derive(Clone, Copy)]
    struct Item {
        id: (usize, usize),
        segment: bool,
        lo: Point,
        hi: Point,
    }
    let mut items = Vec::with_capacity(2 * shape.curves.iter().map(Vec::len).sum::<usize>());
    for (c, pts) in shape.curves.iter().enumerate() {
        // In order of increasing r along each curve where it is monotone (the
        // caps from the axis, the meniscus from the triple line).
        let order: Vec<usize> = if c == 2 { (0..pts.len()).rev().collect() } else { (0..pts.len()).collect() };
        let kept = |i: usize| keep.is_none_or(|k| k[c][i]);
        for i in order {
            if !(c > 0 && is_triple(shape, (c, i))) && kept(i) {
                let [lo, hi] = node_box(shape, dx, (c, i), radius);
                items.push(Item { id: (c, i), segment: false, lo, hi });
            }
            if i + 1 < pts.len() && (kept(i) || kept(i + 1)) {
                let [lo, hi] = segment_box(shape, dx, (c, i));
                items.push(Item { id: (c, i), segment: true, lo, hi });
            }
        }
    }
    let items = sorted_by(items, |it| it.lo.r);

    // The sweep: each box meets the boxes of the other kind still open at
    // its lower r edge; a list is pruned as the other kind walks it.
    struct Open {
        hi_r: f64,
        lo_z: f64,
        hi_z: f64,
        id: (usize, usize),
    }
    let mut out = Vec::new();
    let mut open: [Vec<Open>; 2] = [Vec::new(), Vec::new()];
    for it in &items {
        let kind = usize::from(it.segment);
        let others = &mut open[1 - kind];
        let mut k = 0;
        while k < others.len() {
            let o = &others[k];
            if o.hi_r < it.lo.r {
                others.swap_remove(k);
                continue;
            }
            if it.lo.z <= o.hi_z && o.lo_z <= it.hi.z {
                let (node, segment) = if it.segment { (o.id, it.id) } else { (it.id, o.id) };
                if !shares_node(shape, node, segment) {
                    out.push(Pair { node, segment });
                }
            }
            k += 1;
        }
        open[kind].push(Open { hi_r: it.hi.r, lo_z: it.lo.z, hi_z: it.hi.z, id: it.id });
    }
    out
}

/// `items` in order of non-decreasing `key` (finite): a counting sort into
/// as many buckets of equal width, then each bucket by insertion — the
/// boxes spread along the curves, a few per bucket (a comparison sort of
/// the ≈ 1200 boxes was 40 % of the broad phase).
fn sorted_by<T: Copy>(items: Vec<T>, key: impl Fn(&T) -> f64) -> Vec<T> {
    let n = items.len();
    let keys: Vec<f64> = items.iter().map(&key).collect();
    let (lo, hi) = keys.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &k| (a.min(k), b.max(k)));
    if n < 2 || hi <= lo {
        return items;
    }
    // Monotone in the key: a smaller key never lands in a later bucket.
    let scale = n as f64 / (hi - lo);
    let bucket = |k: f64| (((k - lo) * scale) as usize).min(n - 1);
    let mut start = vec![0u32; n + 1];
    for &k in &keys {
        start[bucket(k) + 1] += 1;
    }
    for b in 0..n {
        start[b + 1] += start[b];
    }
    let mut next = start.clone();
    let mut order = vec![0u32; n];
    for (i, &k) in keys.iter().enumerate() {
        let b = bucket(k);
        order[next[b] as usize] = i as u32;
        next[b] += 1;
    }
    for b in 0..n {
        let run = &mut order[start[b] as usize..start[b + 1] as usize];
        if run.len() > 16 {
            run.sort_unstable_by(|&i, &j| keys[i as usize].total_cmp(&keys[j as usize]));
            continue;
        }
        for m in 1..run.len() {
            let (v, kv) = (run[m], keys[run[m] as usize]);
            let mut l = m;
            while l > 0 && keys[run[l - 1] as usize] > kv {
                run[l] = run[l - 1];
                l -= 1;
            }
            run[l] = v;
        }
    }
    order.iter().map(|&i| items[i as usize]).collect()
}

/// Node `(c, i)` at `shape` and, with a step, at `shape` + `dx`.
fn swept(shape: &Shape, dx: Option<&Shape>, (c, i): (usize, usize)) -> [Point; 2] {
    let p = shape.curves[c][i];
    [p, dx.map_or(p, |d| Point::new(p.r + d.curves[c][i].r, p.z + d.curves[c][i].z))]
}

/// Bounding box [lo, hi] of `pts`, padded by `pad`. Plain comparisons
/// (finite coordinates), as in [`Pair::box_gap`].
fn bounding(pts: &[Point], pad: f64) -> [Point; 2] {
    let (mut lo, mut hi) = (pts[0], pts[0]);
    for p in &pts[1..] {
        lo = Point::new(if p.r < lo.r { p.r } else { lo.r }, if p.z < lo.z { p.z } else { lo.z });
        hi = Point::new(if p.r > hi.r { p.r } else { hi.r }, if p.z > hi.z { p.z } else { hi.z });
    }
    [Point::new(lo.r - pad, lo.z - pad), Point::new(hi.r + pad, hi.z + pad)]
}

/// The box of a node's positions (see [`swept`]), padded by `pad`.
fn node_box(shape: &Shape, dx: Option<&Shape>, node: (usize, usize), pad: f64) -> [Point; 2] {
    bounding(&swept(shape, dx, node), pad)
}

/// The box of a segment's end positions (see [`swept`]).
fn segment_box(shape: &Shape, dx: Option<&Shape>, (c, i): (usize, usize)) -> [Point; 2] {
    let ([p, q], [a, b]) = (swept(shape, dx, (c, i)), swept(shape, dx, (c, i + 1)));
    bounding(&[p, q, a, b], 0.0)
}

/// Whether two boxes meet: the test of the sweep in [`near_pairs`].
fn boxes_meet([lo, hi]: [Point; 2], [olo, ohi]: [Point; 2]) -> bool {
    lo.r <= ohi.r && olo.r <= hi.r && lo.z <= ohi.z && olo.z <= hi.z
}

/// Sorted pairs with the position of each node's first pair: membership
/// scans the node's few pairs (binary searches of the ≈ 3000 watched pairs
/// were a third of a step bound).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PairSet {
    pairs: Vec<Pair>,
    /// Per curve, per node and one past the last: where its pairs start.
    first: [Vec<u32>; 3],
}

impl PairSet {
    /// The set of `pairs` of the curves of `shape`.
    pub fn new(mut pairs: Vec<Pair>, shape: &Shape) -> Self {
        pairs.sort_unstable();
        pairs.dedup();
        let mut k = 0;
        let first = std::array::from_fn(|c| {
            (0..=shape.curves[c].len())
                .map(|i| {
                    while k < pairs.len() && pairs[k].node < (c, i) {
                        k += 1;
                    }
                    k as u32
                })
                .collect()
        });
        Self { pairs, first }
    }

    /// Whether `pair` is in the set.
    pub fn contains(&self, pair: &Pair) -> bool {
        let (c, i) = pair.node;
        let Some(&[a, b]) = self.first[c].get(i..i + 2) else { return false };
        self.pairs[a as usize..b as usize].iter().any(|p| p.segment == pair.segment)
    }
}

impl std::ops::Deref for PairSet {
    type Target = [Pair];
    fn deref(&self) -> &[Pair] {
        &self.pairs
    }
}

/// Whether every pair within `d_hat` at `shape` is among the sorted
/// `candidates`, i.e. the barrier misses none there.
pub fn covers(shape: &Shape, candidates: &PairSet, d_hat: f64) -> bool {
    near_pairs(shape, None, d_hat, None).iter().all(|p| candidates.contains(p) || p.distance(shape) >= d_hat)
}

/// Bounds on the fraction α ≤ 1 of a step `dx` (per-node displacements of
/// the shape `from`) set by the contact lists (see [`step_bounds`]).
#[derive(Clone, Debug, PartialEq)]
pub struct StepBounds {
    /// 0.8 of the first time of impact of a candidate pair.
    pub impact: f64,
    /// Largest α keeping every watched pair at least d̂ apart, by the bound
    /// d(α) ≥ d(0) − α max(|δp − δa|, |δp − δb|).
    pub watched: f64,
    /// The watched pairs that set `watched` (those a step wants within d̂).
    pub approaching: Vec<Pair>,
    /// Largest α keeping every pair outside both lists at least d̂ apart.
    pub unlisted: f64,
    /// Whether a pair that sets `unlisted` lies within the search radius at
    /// `from` — one that a refresh of the lists would take in.
    pub refreshable: bool,
}

/// The step fraction bounds of the sorted lists `candidates` and `watched`
/// (made at the shape `listed_at` with search radius `radius`) along `dx`.
/// One broad phase of the step's swept boxes finds the pairs that can come
/// within `d_hat` along it (the node's swept box within d̂, in the ∞-norm,
/// of the segment's):
/// only those can collide, so the time of impact is sought among its
/// candidates, and its pairs outside both lists are kept beyond d̂. A fixed
/// candidate set stays valid for a step of any length this way: only
/// relative motion counts, so a drop that translates or shrinks as a whole
/// keeps its candidates. Every watched pair is bounded, found or not: the
/// bound is conservative, and it damps the steps of a forming fold (bounding
/// only the found ones took twenty benchmark draws from a median of 376 to
/// 603 Newton iterations).
///
/// The broad phase is narrowed where it cannot find a limiting pair: a pair
/// outside both lists was more than `radius` apart at `listed_at`, and along
/// the step its distance falls by at most its relative displacement from
/// there, max(|δp − δa|, |δp − δb|) ≤ u_p + max(u_a, u_b) with
/// u = |x − x_listed| + |dx| per node; it can come within d̂ only where that
/// reaches `radius` − `d_hat`, so only if u_p and u_a or u_b reach
/// `radius` − `d_hat` − max u. The broad phase searches the pairs of those
/// nodes, none when max u is below half of it, and finds every pair that
/// can limit. Along a benchmark contact draw (the lists made at refreshes
/// only) 20 of 230 calls skip it and 77 are narrowed (to ≈ 19 % of the
/// nodes); in the rest some node has moved further than `radius` − `d_hat`.
pub fn step_bounds(
    from: &Shape,
    dx: &Shape,
    listed_at: &Shape,
    candidates: &PairSet,
    watched: &PairSet,
    d_hat: f64,
    radius: f64,
) -> StepBounds {
    let speeds: [Vec<f64>; 3] =
        std::array::from_fn(|c| dx.curves[c].iter().map(|d| (d.r * d.r + d.z * d.z).sqrt()).collect());
    let meet = |p: &&Pair| boxes_meet(node_box(from, Some(dx), p.node, d_hat), segment_box(from, Some(dx), p.segment));
    let (mut watched_step, mut impact) = ((1.0, Vec::new()), 1.0);
    // The factor leaves room for the round-off of the distances and boxes.
    let reach = (1.0 - 1e-9) * (radius - d_hat);
    let counts = |s: &Shape| s.curves.each_ref().map(Vec::len);
    assert_eq!(counts(from), counts(listed_at), "the lists were made for other curves");
    let drift: [Vec<f64>; 3] = std::array::from_fn(|c| {
        let nodes = from.curves[c].iter().zip(&listed_at.curves[c]).zip(&speeds[c]);
        nodes.map(|((p, q), s)| p.distance(*q) + s).collect()
    });
    let most = drift.iter().flatten().fold(0.0, |m: f64, &u| m.max(u));
    if 2.0 * most < reach {
        // The two independent bounds on the two threads, each as serially.
        crate::parallel::join(
            || watched_step = distance_step(from, dx, &speeds, watched, d_hat),
            || impact = impact_step(from, dx, candidates.iter().filter(meet)),
        );
        let (watched, approaching) = watched_step;
        return StepBounds { impact, watched, approaching, unlisted: 1.0, refreshable: false };
    }
    let keep = (most < reach).then(|| drift.map(|u| u.iter().map(|&u| u >= reach - most).collect::<Vec<bool>>()));
    // The broad phase here; on the helper thread (crate::parallel) the
    // watched pairs' bound and the time of impact of the candidates whose
    // swept boxes meet — those the broad phase finds among them, by its own
    // box test. Independent, each as serially.
    let mut near = Vec::new();
    crate::parallel::join(
        || near = near_pairs(from, Some(dx), d_hat, keep.as_ref()),
        || {
            watched_step = distance_step(from, dx, &speeds, watched, d_hat);
            impact = impact_step(from, dx, candidates.iter().filter(meet));
        },
    );
    near.retain(|p| !candidates.contains(p) && !watched.contains(p));
    let (watched, approaching) = watched_step;
    let (unlisted, limiting) = distance_step(from, dx, &speeds, &near, d_hat);
    StepBounds {
        impact,
        watched,
        approaching,
        unlisted,
        refreshable: limiting.iter().any(|p| p.distance(from) < radius),
    }
}

/// Largest step fraction α ≤ 1 along `dx` keeping every pair apart: 0.8 of
/// the first time of impact.
fn impact_step<'a>(from: &Shape, dx: &Shape, pairs: impl Iterator<Item = &'a Pair>) -> f64 {
    let at = |s: &Shape, (c, i): (usize, usize)| s.curves[c][i];
    let mut alpha: f64 = 1.0;
    for pr in pairs {
        let (p, dp) = (at(from, pr.node), at(dx, pr.node));
        let (c, i) = pr.segment;
        let (a, b) = (from.curves[c][i], from.curves[c][i + 1]);
        let (da, db) = (dx.curves[c][i], dx.curves[c][i + 1]);
        if let Some(t) = time_of_impact(p, dp, a, da, b, db) {
            alpha = alpha.min(0.8 * t);
        }
    }
    alpha
}

/// Largest step fraction α ≤ 1 along `dx` keeping every pair at least
/// `d_hat` apart, and the pairs that limited it. Bound: every point of the
/// moved segment is a convex combination of its moved ends, so
/// d(α) ≥ d(0) − α max(|δp − δa|, |δp − δb|) (relative motion only: a
/// curve moving as a whole does not approach itself). `speeds` holds |δ|
/// per node: |δp| + max(|δa|, |δb|) bounds the relative speed, so most
/// pairs are passed on their box gap alone.
fn distance_step(from: &Shape, dx: &Shape, speeds: &[Vec<f64>; 3], pairs: &[Pair], d_hat: f64) -> (f64, Vec<Pair>) {
    let at = |s: &Shape, (c, i): (usize, usize)| s.curves[c][i];
    let mut alpha: f64 = 1.0;
    let mut limiting = Vec::new();
    for pr in pairs {
        let (c, i) = pr.segment;
        let bound = speeds[pr.node.0][pr.node.1] + speeds[c][i].max(speeds[c][i + 1]);
        let gap = pr.box_gap(from);
        // Most pairs are many d̂ apart: the box gap decides without the
        // distance (the factor leaves room for the bound's round-off).
        if gap - bound * (1.0 + 1e-12) >= d_hat {
            continue;
        }
        let dp = at(dx, pr.node);
        let speed = dp.distance(dx.curves[c][i]).max(dp.distance(dx.curves[c][i + 1]));
        if speed == 0.0 || gap - speed >= d_hat {
            continue;
        }
        let d = pr.distance(from);
        if d - speed < d_hat {
            alpha = alpha.min(((d - d_hat) / speed).max(0.0));
            limiting.push(*pr);
        }
    }
    (alpha, limiting)
}

/// Contact of one cap element with another curve.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ContactInterval {
    /// Start (s0).
    pub s0_start: f64,
    /// End (s0).
    pub s0_end: f64,
    /// The curves it touches ("self" for the cap itself).
    pub with: Vec<&'static str>,
}

/// Per node of each curve: barrier pressure (force per unit area) and the
/// curves it is pushed by.
pub fn node_pressures(shape: &Shape, pairs: &[Pair], barrier: &Barrier) -> [Vec<(f64, Vec<usize>)>; 3] {
    let mut out: [Vec<(f64, Vec<usize>)>; 3] = std::array::from_fn(|c| vec![(0.0, Vec::new()); shape.curves[c].len()]);
    for pr in pairs {
        let (c, i) = pr.segment;
        let d = pr.distance(shape);
        if d >= barrier.d_hat {
            continue;
        }
        // Repulsion per unit area of the node: κ |b'(d)|.
        let pressure = barrier.kappa * barrier.repulsion(d);
        for (curve, idx, other) in [(pr.node.0, pr.node.1, c), (c, i, pr.node.0), (c, i + 1, pr.node.0)] {
            let e = &mut out[curve][idx];
            e.0 = e.0.max(pressure);
            if !e.1.contains(&other) {
                e.1.push(other);
            }
        }
    }
    out
}

/// Contact intervals of cap `cap` in s0 (node s0 values `s0`), from the
/// node pressures: maximal runs of elements with a node in contact.
pub fn cap_intervals(cap: usize, s0: &[f64], pressures: &[(f64, Vec<usize>)]) -> Vec<ContactInterval> {
    let mut out: Vec<ContactInterval> = Vec::new();
    for e in 0..s0.len() - 1 {
        let (pa, pb) = (&pressures[e], &pressures[e + 1]);
        if pa.0 <= 0.0 && pb.0 <= 0.0 {
            continue;
        }
        let mut with: Vec<&'static str> =
            pa.1.iter().chain(&pb.1).map(|&c| if c == cap { "self" } else { CURVE_NAMES[c] }).collect();
        with.sort();
        with.dedup();
        match out.last_mut() {
            Some(last) if (last.s0_end - s0[e]).abs() < 1e-15 => {
                last.s0_end = s0[e + 1];
                for w in with {
                    if !last.with.contains(&w) {
                        last.with.push(w);
                    }
                }
            }
            _ => out.push(ContactInterval { s0_start: s0[e], s0_end: s0[e + 1], with }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(n: usize, z: f64, r0: f64, r1: f64) -> Vec<Point> {
        (0..=n).map(|i| Point::new(r0 + (r1 - r0) * i as f64 / n as f64, z)).collect()
    }

    #[test]
    fn broad_phase_finds_exactly_the_close_pairs() {
        // Three horizontal curves meeting at (1, ·) is not needed: use two
        // parallel lines 0.05 apart and a far one; compare with brute force.
        let shape = Shape { curves: [line(10, 1.0, 0.0, 1.0), line(10, 1.05, 0.0, 0.99), line(10, 3.0, 2.0, 1.0)] };
        let radius = 0.06;
        let (found, watched) = candidates(&shape, radius, 0.0);
        assert!(watched.iter().all(|p| p.node.0 == p.segment.0));
        let mut brute = Vec::new();
        for (nc, pts) in shape.curves.iter().enumerate() {
            for (ni, p) in pts.iter().enumerate() {
                if nc > 0 && ni + 1 == pts.len() {
                    continue;
                }
                for (sc, spts) in shape.curves.iter().enumerate() {
                    for (si, w) in spts.windows(2).enumerate() {
                        let inside = p.r >= w[0].r.min(w[1].r) - radius
                            && p.r <= w[0].r.max(w[1].r) + radius
                            && p.z >= w[0].z.min(w[1].z) - radius
                            && p.z <= w[0].z.max(w[1].z) + radius;
                        if inside && !shares_node(&shape, (nc, ni), (sc, si)) && nc != sc {
                            brute.push(Pair { node: (nc, ni), segment: (sc, si) });
                        }
                    }
                }
            }
        }
        brute.sort();
        assert_eq!(found, brute);
        assert!(found.iter().any(|p| p.node.0 == 0 && p.segment.0 == 1));
        assert!(!found.iter().any(|p| p.node.0 == 2 || p.segment.0 == 2));
    }

    /// A wiggly three-curve shape (a cap folded back near its end) and a
    /// step, from a seeded generator.
    fn wiggly(seed: u64) -> (Shape, Shape) {
        let mut state = seed;
        let mut rnd = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut curve = |n: usize, z: f64, phase: f64, fold: bool| -> Vec<Point> {
            (0..=n)
                .map(|i| {
                    let t = i as f64 / n as f64;
                    let r = if fold && t > 0.7 { 1.4 - t } else { t };
                    Point::new(r + 0.005 * rnd(), z + 0.02 * (9.0 * t + phase).sin() + 0.005 * rnd())
                })
                .collect()
        };
        let shape =
            Shape { curves: [curve(60, 1.0, 0.0, false), curve(60, 1.01, 1.0, true), curve(40, 1.02, 2.0, false)] };
        let dx = Shape {
            curves: std::array::from_fn(|c| {
                (0..shape.curves[c].len()).map(|_| Point::new(0.02 * rnd(), 0.02 * rnd())).collect()
            }),
        };
        (shape, dx)
    }

    #[test]
    fn the_sweep_finds_exactly_the_pairs_whose_boxes_meet() {
        for seed in 0..20 {
            let (shape, dx) = wiggly(seed);
            for step in [None, Some(&dx)] {
                let radius = 0.004 * (1 + seed % 4) as f64;
                let mut found = near_pairs(&shape, step, radius, None);
                found.sort();
                let mut brute = Vec::new();
                for (nc, pts) in shape.curves.iter().enumerate() {
                    for ni in 0..pts.len() {
                        if nc > 0 && is_triple(&shape, (nc, ni)) {
                            continue;
                        }
                        for (sc, spts) in shape.curves.iter().enumerate() {
                            for si in 0..spts.len() - 1 {
                                let meet = boxes_meet(
                                    node_box(&shape, step, (nc, ni), radius),
                                    segment_box(&shape, step, (sc, si)),
                                );
                                if meet && !shares_node(&shape, (nc, ni), (sc, si)) {
                                    brute.push(Pair { node: (nc, ni), segment: (sc, si) });
                                }
                            }
                        }
                    }
                }
                brute.sort();
                assert!(brute.len() > 10, "seed {seed}: {} pairs", brute.len());
                assert_eq!(found, brute, "seed {seed}, step {}", step.is_some());
            }
        }
    }

    #[test]
    fn a_narrowed_or_skipped_broad_phase_gives_the_bounds_of_the_full_one() {
        // Lists made at `listed_at`, steps from shapes that drifted from it:
        // the bounds must be those of the full broad phase (forced by lists
        // "made" at a shape far away: nothing is then narrowed).
        let (d_hat, radius) = (0.002, 0.012);
        let reach = radius - d_hat;
        let (mut cases, mut limited) = ([0; 3], 0);
        for seed in 0..40 {
            let (listed_at, field) = wiggly(seed);
            let (_, drift) = wiggly(seed + 1000);
            let (cands, watched) = candidates(&listed_at, radius, 0.0);
            let (cands, watched) = (PairSet::new(cands, &listed_at), PairSet::new(watched, &listed_at));
            let far = nowhere(&listed_at);
            for scale in [0.05, 0.15, 0.3, 0.6, 1.5] {
                let from = moved(&listed_at, &drift, scale * 0.5);
                let dx = moved(&uniform(&listed_at, |_| Point::new(0.0, 0.0)), &field, scale * 0.5);
                let b = step_bounds(&from, &dx, &listed_at, &cands, &watched, d_hat, radius);
                let full = step_bounds(&from, &dx, &far, &cands, &watched, d_hat, radius);
                assert_eq!(b, full, "seed {seed}, scale {scale}");
                let most = (0..3)
                    .flat_map(|c| (0..from.curves[c].len()).map(move |i| (c, i)))
                    .map(|(c, i)| {
                        from.curves[c][i].distance(listed_at.curves[c][i])
                            + dx.curves[c][i].distance(Point::new(0.0, 0.0))
                    })
                    .fold(0.0, f64::max);
                let class = if 2.0 * most < reach {
                    0
                } else if most < reach {
                    1
                } else {
                    2
                };
                cases[class] += 1;
                limited += usize::from(full.unlisted < 1.0 && class == 1);
            }
        }
        // Two caps just beyond the search radius closing on each other, each
        // by less than reach/2 since the lists and along the step: narrowed,
        // and the pairs across them limit.
        let listed_at = Shape {
            curves: [line(20, 1.0, 0.0, 1.0), line(20, 1.0 + 1.05 * radius, 0.0, 1.0), line(10, 3.0, 0.85, 0.15)],
        };
        let (cands, watched) = candidates(&listed_at, radius, 0.0);
        let (cands, watched) = (PairSet::new(cands, &listed_at), PairSet::new(watched, &listed_at));
        let far = nowhere(&listed_at);
        let toward = |f: f64| uniform(&listed_at, move |c| Point::new(0.0, [f, -f, 0.0][c] * reach));
        for k in 0..10 {
            let (before, along) = (0.3 + 0.01 * k as f64, 0.26 - 0.01 * k as f64);
            let from = moved(&listed_at, &toward(before), 1.0);
            let b = step_bounds(&from, &toward(along), &listed_at, &cands, &watched, d_hat, radius);
            assert_eq!(b, step_bounds(&from, &toward(along), &far, &cands, &watched, d_hat, radius), "case {k}");
            cases[1] += 1;
            limited += usize::from(b.unlisted < 1.0);
        }
        println!("skipped / narrowed / full: {cases:?}, unlisted pairs limiting {limited} narrowed ones");
        assert!(cases.iter().all(|&n| n >= 10) && limited >= 10, "{cases:?} {limited}");
    }

    #[test]
    fn pairs_sorted_by_node_are_in_the_order_of_a_comparison_sort() {
        for seed in 0..10 {
            let (shape, dx) = wiggly(seed);
            let pairs = near_pairs(&shape, Some(&dx), 0.01, None);
            let mut expect = pairs.clone();
            expect.sort_unstable();
            assert!(expect.len() > 100);
            assert_eq!(sorted_pairs(pairs, &shape), expect, "seed {seed}");
        }
    }

    #[test]
    fn the_bucket_sort_orders_ties_clusters_and_negative_keys() {
        let keys: Vec<f64> =
            (0..500).map(|i| ((i * 37) % 101) as f64 * if i % 7 == 0 { 1e-9 } else { 1.0 } - 3.0).collect();
        for n in [0, 1, 2, 17, 500] {
            let sorted = sorted_by(keys[..n].to_vec(), |&k| k);
            let mut expect = keys[..n].to_vec();
            expect.sort_by(f64::total_cmp);
            assert_eq!(sorted, expect, "n = {n}");
        }
        assert_eq!(sorted_by(vec![2.0; 40], |&k| k), vec![2.0; 40]);
    }

    #[test]
    fn a_pair_set_holds_exactly_its_pairs() {
        let (shape, _) = wiggly(3);
        let (cands, watched) = candidates(&shape, 0.05, 0.0);
        let set = PairSet::new(cands.clone(), &shape);
        assert_eq!(&set[..], &cands[..]);
        assert!(!cands.is_empty() && !watched.is_empty());
        for p in cands.iter().chain(&watched) {
            assert_eq!(set.contains(p), cands.binary_search(p).is_ok(), "{p:?}");
        }
        let far = Pair { node: (2, 0), segment: (0, 59) };
        assert!(!set.contains(&far) && !PairSet::default().contains(&far));
    }

    #[test]
    fn candidates_cover_the_pairs_within_d_hat_and_a_missing_one_is_noticed() {
        let shape = Shape { curves: [line(10, 1.0, 0.0, 1.0), line(10, 1.05, 0.0, 0.99), line(10, 3.0, 0.85, 0.15)] };
        let d_hat = 0.055;
        let (cands, _) = candidates(&shape, d_hat + 0.01, 0.0);
        assert!(covers(&shape, &PairSet::new(cands.clone(), &shape), d_hat));
        // Drop one pair of curves 0 and 1 (0.05 apart, within d̂).
        let k = cands.iter().position(|p| p.node.0 == 0 && p.segment.0 == 1 && p.distance(&shape) < d_hat).unwrap();
        let mut missing = cands.clone();
        missing.remove(k);
        assert!(!covers(&shape, &PairSet::new(missing, &shape), d_hat));
        // Pairs beyond d̂ need not be listed.
        assert!(covers(&shape, &PairSet::default(), 0.04));
    }

    /// `shape` + α `dx`.
    fn moved(shape: &Shape, dx: &Shape, alpha: f64) -> Shape {
        Shape {
            curves: std::array::from_fn(|c| {
                shape.curves[c]
                    .iter()
                    .zip(&dx.curves[c])
                    .map(|(p, d)| Point::new(p.r + alpha * d.r, p.z + alpha * d.z))
                    .collect()
            }),
        }
    }

    /// Smallest distance over all pairs (no shared node) at `shape` + α `dx`.
    fn min_distance(shape: &Shape, dx: &Shape, alpha: f64) -> f64 {
        let moved = moved(shape, dx, alpha);
        let mut d = f64::INFINITY;
        for (nc, pts) in moved.curves.iter().enumerate() {
            for ni in 0..pts.len() {
                for (sc, spts) in moved.curves.iter().enumerate() {
                    for si in 0..spts.len() - 1 {
                        let pair = Pair { node: (nc, ni), segment: (sc, si) };
                        if nc != sc && !shares_node(&moved, pair.node, pair.segment) {
                            d = d.min(pair.distance(&moved));
                        }
                    }
                }
            }
        }
        d
    }

    fn uniform(shape: &Shape, f: impl Fn(usize) -> Point) -> Shape {
        Shape { curves: std::array::from_fn(|c| vec![f(c); shape.curves[c].len()]) }
    }

    /// `shape` moved far away: lists "made" there narrow no broad phase.
    fn nowhere(shape: &Shape) -> Shape {
        moved(shape, &uniform(shape, |_| Point::new(1.0, 1.0)), 10.0)
    }

    #[test]
    fn steps_keep_every_unlisted_pair_beyond_d_hat_and_rigid_motion_is_free() {
        let shape = Shape { curves: [line(10, 1.0, 0.0, 1.0), line(10, 1.05, 0.0, 0.99), line(10, 3.0, 0.85, 0.15)] };
        let (d_hat, radius) = (0.01, 0.06);
        let (cands, watched) = candidates(&shape, radius, 0.0);
        let (cands, watched, none) =
            (PairSet::new(cands, &shape), PairSet::new(watched, &shape), PairSet::new(vec![], &shape));
        // Empty lists are made nowhere near: every pair outside them counts.
        let far = nowhere(&shape);
        let unlisted = |dx: &Shape, cands: &PairSet| {
            let at = if cands.is_empty() { &far } else { &shape };
            let b = step_bounds(&shape, dx, at, cands, &watched, d_hat, radius);
            (b.unlisted, b.refreshable)
        };
        // The whole drop translating by far more than the search radius:
        // nothing comes closer, nothing limits.
        let shift = uniform(&shape, |_| Point::new(0.3, -0.2));
        let b = step_bounds(&shape, &shift, &far, &none, &none, d_hat, radius);
        assert_eq!((b.impact, b.watched, b.unlisted, b.refreshable), (1.0, 1.0, 1.0, false));
        // Curve 2 falling through curve 1: its pairs are not listed, the step
        // stops with every pair still beyond d̂, and no refresh would help
        // (curve 2 starts far outside the search radius).
        let fall = uniform(&shape, |c| Point::new(0.0, if c == 2 { -2.5 } else { 0.0 }));
        let (alpha, refreshable) = unlisted(&fall, &cands);
        assert!(alpha > 0.5 && alpha < 1.0 && !refreshable, "{alpha} {refreshable}");
        for k in 0..=100 {
            let d = min_distance(&shape, &fall, alpha * k as f64 / 100.0);
            assert!(d >= d_hat * (1.0 - 1e-12), "pair within d̂ at α = {}: {d}", alpha * k as f64 / 100.0);
        }
        let crossed = (0..=100).any(|k| min_distance(&shape, &fall, alpha + (1.0 - alpha) * k as f64 / 100.0) < d_hat);
        assert!(crossed, "the full step passes through curves 0 and 1");
        // Curves 0 and 1 closing their 0.05 gap: those pairs are listed
        // (the collision check of the candidates handles them), so the
        // broad phase leaves the step alone; unlisted, they limit it, and a
        // refresh would list them.
        let close = uniform(&shape, |c| Point::new(0.0, if c == 0 { 0.045 } else { 0.0 }));
        assert_eq!(unlisted(&close, &cands).0, 1.0);
        let (alpha, refreshable) = unlisted(&close, &none);
        assert!(alpha < 1.0 && refreshable, "{alpha} {refreshable}");
    }

    /// The bound of [`distance_step`] with no prefilter.
    fn every_distance_step(from: &Shape, dx: &Shape, pairs: &[Pair], d_hat: f64) -> (f64, Vec<Pair>) {
        let (mut alpha, mut limiting) = (1.0f64, Vec::new());
        for pr in pairs {
            let (c, i) = pr.segment;
            let dp = dx.curves[pr.node.0][pr.node.1];
            let speed = dp.distance(dx.curves[c][i]).max(dp.distance(dx.curves[c][i + 1]));
            let d = pr.distance(from);
            if speed > 0.0 && d - speed < d_hat {
                alpha = alpha.min(((d - d_hat) / speed).max(0.0));
                limiting.push(*pr);
            }
        }
        (alpha, limiting)
    }

    #[test]
    fn the_step_bounds_are_those_of_every_pair_checked() {
        // A cap folding onto itself: a hairpin whose legs are 0.03…0.05 apart,
        // its watched pairs (along the arc) and candidates (across the fold).
        let (d_hat, radius) = (0.01, 0.08);
        let mut leg: Vec<Point> = (0..=20).map(|i| Point::new(0.05 * i as f64, 0.0)).collect();
        leg.extend((0..=20).rev().map(|i| Point::new(0.05 * i as f64 + 0.002, 0.03 + 0.001 * i as f64)));
        let shape = Shape { curves: [leg, line(10, 3.0, 0.5, 2.0), line(10, 3.0, 2.5, 2.0)] };
        let (cands, watched) = candidates(&shape, radius, 0.0);
        let (cands, watched) = (PairSet::new(cands, &shape), PairSet::new(watched, &shape));
        assert!(cands.len() > 20 && watched.len() > 20);
        // Steps squeezing the legs together (through each other in the
        // last), shearing them, wiggling every node, and both.
        let (mut limited, mut colliding) = (false, false);
        for (k, (sq, sh, wiggle)) in
            [(0.6, 0.0, 0.0), (0.0, 0.2, 0.0), (0.8, 0.1, 0.004), (0.0, 0.0, 0.02), (1.5, 0.03, 0.0)]
                .into_iter()
                .enumerate()
        {
            let mut dx = uniform(&shape, |_| Point::new(0.0, 0.0));
            for (i, d) in dx.curves[0].iter_mut().enumerate() {
                let upper = if i > 20 { 1.0 } else { 0.0 };
                let w = wiggle * ((7 * i) as f64).sin();
                *d = Point::new(upper * sh + w, -upper * sq * 0.03 + w * ((3 * i) as f64).cos());
            }
            let b = step_bounds(&shape, &dx, &shape, &cands, &watched, d_hat, radius);
            // The broad phase sees every candidate's collision, and the
            // prefilter passes only pairs that cannot limit.
            assert_eq!(b.impact, impact_step(&shape, &dx, cands.iter()), "step {k}");
            let (alpha, mut limiting) = every_distance_step(&shape, &dx, &watched, d_hat);
            let mut approaching = b.approaching.clone();
            approaching.sort();
            limiting.sort();
            assert_eq!((b.watched, approaching), (alpha, limiting), "step {k}");
            (limited, colliding) = (limited || b.watched < 1.0, colliding || b.impact < 1.0);
            // What the lists rely on: along the allowed step no watched
            // pair comes within d̂ (to round-off: the bound is tight).
            let allowed = b.watched.min(b.impact);
            for j in 0..=50 {
                let t = allowed * j as f64 / 50.0;
                let at = moved(&shape, &dx, t);
                let closest = watched.iter().map(|p| p.distance(&at)).fold(f64::INFINITY, f64::min);
                assert!(closest >= d_hat * (1.0 - 1e-12), "step {k}: a watched pair {closest} apart at α = {t}");
            }
        }
        assert!(limited && colliding, "the steps exercise both bounds");
    }
}

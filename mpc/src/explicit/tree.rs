//! Fast evaluation of the explicit law: flat tables and a binary search tree over
//! region facets (Tøndel, Johansen & Bemporad, "Evaluation of piecewise affine control
//! via binary search tree", Automatica 2003).
//!
//! Each node holds one hyperplane `hᵀx ≤ k`; a region goes to the side its vertices lie
//! on (to both when the plane cuts it). The plane at a node is the facet of a candidate
//! region that best balances the two sides. A leaf lists the regions that may contain
//! its points; evaluation descends the tree and tests the leaf's regions row by row.
//! The exported C header and Rust table ([`super::export`]) run this same loop.

use super::ExplicitLaw;
use nalgebra::{DMatrix, DVector};

/// Membership tolerance of [`PointLocation::evaluate`] (rows have unit norm, so a
/// distance): a state within it of a region counts as inside.
pub const EVAL_TOL: f64 = 1e-9;

/// A candidate plane at a node: (worst side, both sides' total, h, k, left, right).
type Split = (usize, usize, DVector<f64>, f64, Vec<usize>, Vec<usize>);

/// The law as flat tables with a search tree.
#[derive(Debug, Clone, PartialEq)]
pub struct PointLocation {
    /// State dimension d.
    pub d: usize,
    /// Input dimension.
    pub nu: usize,
    /// Region rows, `d + 1` numbers each: `h₁ … h_d k` for `hᵀx ≤ k`.
    pub rows: Vec<f64>,
    /// Region r's rows are `row_start[r] .. row_start[r + 1]`.
    pub row_start: Vec<u32>,
    /// Per region, per input i: `F_i1 … F_id g_i` (`nu · (d + 1)` numbers).
    pub law: Vec<f64>,
    /// Tree nodes, `d + 1` numbers each: the plane `hᵀx ≤ k`.
    pub nodes: Vec<f64>,
    /// Per node: the child for `hᵀx ≤ k`, then for `hᵀx > k`. A child `c ≥ 0` is a node,
    /// `c < 0` the leaf `−c − 1`.
    pub children: Vec<i32>,
    /// Leaf l's regions are `leaf_regions[leaf_start[l] .. leaf_start[l + 1]]`.
    pub leaf_start: Vec<u32>,
    /// Regions per leaf.
    pub leaf_regions: Vec<u32>,
    /// The root: a node (≥ 0) or a leaf (< 0).
    pub root: i32,
}

impl PointLocation {
    /// Tables and search tree of `law`.
    pub fn new(law: &ExplicitLaw) -> Self {
        let d = law.dim();
        let nu = law.nu();
        let mut rows = Vec::new();
        let mut row_start = vec![0u32];
        let mut table = Vec::new();
        for (r, reg) in law.regions.iter().enumerate() {
            for i in 0..reg.h.nrows() {
                rows.extend(reg.h.row(i).iter());
                rows.push(reg.k[i]);
            }
            row_start.push((rows.len() / (d + 1)) as u32);
            let (f, g) = law.input_map(r);
            for i in 0..nu {
                table.extend(f.row(i).iter());
                table.push(g[i]);
            }
        }
        let vertices: Vec<Option<Vec<DVector<f64>>>> =
            law.regions.iter().map(|r| vertices(&r.h, &r.k)).collect();
        let mut out = Self {
            d,
            nu,
            rows,
            row_start,
            law: table,
            nodes: Vec::new(),
            children: Vec::new(),
            leaf_start: vec![0],
            leaf_regions: Vec::new(),
            root: -1,
        };
        let all: Vec<usize> = (0..law.regions.len()).collect();
        if vertices.iter().all(|v| v.is_some()) {
            let verts: Vec<Vec<DVector<f64>>> = vertices
                .into_iter()
                .map(|v| v.unwrap_or_default())
                .collect();
            out.root = out.build(law, &verts, all, 0);
        } else {
            out.root = out.leaf(&all);
        }
        out
    }

    fn leaf(&mut self, regions: &[usize]) -> i32 {
        self.leaf_regions.extend(regions.iter().map(|&r| r as u32));
        self.leaf_start.push(self.leaf_regions.len() as u32);
        -((self.leaf_start.len() - 1) as i32)
    }

    fn build(
        &mut self,
        law: &ExplicitLaw,
        verts: &[Vec<DVector<f64>>],
        cands: Vec<usize>,
        depth: usize,
    ) -> i32 {
        if cands.len() <= 1 || depth > 48 {
            return self.leaf(&cands);
        }
        let mut best: Option<Split> = None;
        for &r in &cands {
            let reg = &law.regions[r];
            for j in 0..reg.h.nrows() {
                let h = reg.h.row(j).transpose();
                let k = reg.k[j];
                let (mut left, mut right) = (Vec::new(), Vec::new());
                for &c in &cands {
                    let tol = 1e-9 * (1.0 + k.abs());
                    let below = verts[c].iter().all(|v| h.dot(v) <= k + tol);
                    let above = verts[c].iter().all(|v| h.dot(v) >= k - tol);
                    if below {
                        left.push(c);
                    } else if above {
                        right.push(c);
                    } else {
                        left.push(c);
                        right.push(c);
                    }
                }
                let worst = left.len().max(right.len());
                let total = left.len() + right.len();
                if worst >= cands.len() {
                    continue;
                }
                if best.as_ref().is_none_or(|b| (worst, total) < (b.0, b.1)) {
                    best = Some((worst, total, h, k, left, right));
                }
            }
        }
        let Some((_, _, h, k, left, right)) = best else {
            return self.leaf(&cands);
        };
        let node = self.children.len() / 2;
        self.nodes.extend(h.iter());
        self.nodes.push(k);
        self.children.extend([0, 0]);
        let l = self.build(law, verts, left, depth + 1);
        let r = self.build(law, verts, right, depth + 1);
        self.children[2 * node] = l;
        self.children[2 * node + 1] = r;
        node as i32
    }

    /// Number of regions.
    pub fn num_regions(&self) -> usize {
        self.row_start.len() - 1
    }

    /// Depth of the tree (nodes on the longest root-to-leaf path).
    pub fn depth(&self) -> usize {
        fn walk(t: &PointLocation, c: i32) -> usize {
            if c < 0 {
                0
            } else {
                let n = c as usize;
                1 + walk(t, t.children[2 * n]).max(walk(t, t.children[2 * n + 1]))
            }
        }
        walk(self, self.root)
    }

    /// Writes `u(k|k)` at `x` into `u` and returns the region, or `None` (u untouched)
    /// when `x` is outside the feasible set. `x.len()` must be d and `u.len()` nu.
    #[inline]
    pub fn evaluate(&self, x: &[f64], u: &mut [f64]) -> Option<usize> {
        let d = self.d;
        let mut c = self.root;
        while c >= 0 {
            let n = c as usize;
            let p = &self.nodes[n * (d + 1)..(n + 1) * (d + 1)];
            let mut s = 0.0;
            for i in 0..d {
                s += p[i] * x[i];
            }
            c = if s <= p[d] {
                self.children[2 * n]
            } else {
                self.children[2 * n + 1]
            };
        }
        let leaf = (-c - 1) as usize;
        let regions =
            &self.leaf_regions[self.leaf_start[leaf] as usize..self.leaf_start[leaf + 1] as usize];
        'regions: for &r in regions {
            let r = r as usize;
            for row in self.row_start[r] as usize..self.row_start[r + 1] as usize {
                let p = &self.rows[row * (d + 1)..(row + 1) * (d + 1)];
                let mut s = 0.0;
                for i in 0..d {
                    s += p[i] * x[i];
                }
                if s > p[d] + EVAL_TOL {
                    continue 'regions;
                }
            }
            let w = d + 1;
            for (i, ui) in u.iter_mut().enumerate() {
                let f = &self.law[(r * self.nu + i) * w..(r * self.nu + i + 1) * w];
                let mut s = f[d];
                for j in 0..d {
                    s += f[j] * x[j];
                }
                *ui = s;
            }
            return Some(r);
        }
        None
    }
}

/// Vertices of the bounded polytope `{x : H x ≤ k}` by intersecting every d rows; `None`
/// when that would be too many combinations.
fn vertices(h: &DMatrix<f64>, k: &DVector<f64>) -> Option<Vec<DVector<f64>>> {
    let (m, d) = (h.nrows(), h.ncols());
    let mut count: f64 = 1.0;
    for i in 0..d {
        count *= (m - i.min(m)) as f64 / (i + 1) as f64;
    }
    if d == 0 || m < d || count > 2e5 {
        return None;
    }
    let mut out: Vec<DVector<f64>> = Vec::new();
    let mut idx: Vec<usize> = (0..d).collect();
    loop {
        let a = DMatrix::from_fn(d, d, |r, c| h[(idx[r], c)]);
        let b = DVector::from_fn(d, |r, _| k[idx[r]]);
        if let Some(v) = a.lu().solve(&b) {
            if v.iter().all(|x| x.is_finite())
                && (h * &v - k).iter().all(|&s| s <= 1e-9 * (1.0 + v.norm()))
                && !out
                    .iter()
                    .any(|o| (o - &v).norm() <= 1e-10 * (1.0 + v.norm()))
            {
                out.push(v);
            }
        }
        // next combination
        let mut i = d;
        loop {
            if i == 0 {
                return Some(out);
            }
            i -= 1;
            if idx[i] < m - d + i {
                idx[i] += 1;
                for j in i + 1..d {
                    idx[j] = idx[j - 1] + 1;
                }
                break;
            }
        }
    }
}

//! The parameters θ of a problem: the measured state x and, for a problem built with
//! output offsets, the entries of ỹ(0..N) its rows read (Remark 4.2(a)).

use crate::system::LinearSystem;
use crate::tightening::TightenedOutputs;
use nalgebra::{DMatrix, DVector};

/// Which output constraints a problem with offsets is concerned with (Remark 4.2(a)):
/// the polytope rows and cones that its own outputs act on, and the team output
/// entries `ỹ_i` those read. Building only these keeps a subproblem of a large team
/// (P masses: ~P² rows over ~P outputs) the size of its own share. Without offsets
/// every row and cone is kept and `cols` is empty.
pub(super) struct OffsetSupport {
    pub(super) rows: Vec<usize>,
    pub(super) cones: Vec<usize>,
    pub(super) cols: Vec<usize>,
}

impl OffsetSupport {
    pub(super) fn new(out: &TightenedOutputs, sys: &LinearSystem, with_offsets: bool) -> Self {
        let all_cones = (0..out.soc_selectors.len()).collect();
        if !with_offsets {
            return Self {
                rows: (0..out.rows.nrows()).collect(),
                cones: all_cones,
                cols: Vec::new(),
            };
        }
        let acts = |m: &DMatrix<f64>| {
            let (pc, pd) = (m * &sys.c, m * &sys.d);
            move |i: usize| pc.row(i).amax() > 0.0 || pd.row(i).amax() > 0.0
        };
        let row_acts = acts(&out.rows);
        let rows: Vec<usize> = (0..out.rows.nrows()).filter(|&i| row_acts(i)).collect();
        let cones: Vec<usize> = (0..out.soc_selectors.len())
            .filter(|&c| {
                let s = &out.soc_selectors[c];
                let on = acts(s);
                (0..s.nrows()).any(on)
            })
            .collect();
        let mut read = vec![false; sys.ny()];
        for &i in &rows {
            for (k, v) in out.rows.row(i).iter().enumerate() {
                read[k] |= *v != 0.0;
            }
        }
        for &c in &cones {
            for (k, col) in out.soc_selectors[c].column_iter().enumerate() {
                read[k] |= col.amax() > 0.0;
            }
        }
        Self {
            rows,
            cones,
            cols: (0..sys.ny()).filter(|&k| read[k]).collect(),
        }
    }

    /// The kept rows of the output polytope (all of them, uncopied, without offsets).
    pub(super) fn polytope_rows<'a>(
        &self,
        p: &'a DMatrix<f64>,
    ) -> std::borrow::Cow<'a, DMatrix<f64>> {
        if self.rows.len() == p.nrows() {
            std::borrow::Cow::Borrowed(p)
        } else {
            std::borrow::Cow::Owned(p.select_rows(self.rows.iter()))
        }
    }
}

/// The parameter vector of the build, θ = (x, ỹ(0), …, ỹ(N)), each ỹ(j) cut to the
/// entries the problem reads (`cols`); without offsets θ = x.
pub(super) struct ThetaMap {
    nx: usize,
    cols: Vec<usize>,
    with_offsets: bool,
    len: usize,
}

impl ThetaMap {
    pub(super) fn new(
        nx: usize,
        horizon: usize,
        support: &OffsetSupport,
        with_offsets: bool,
    ) -> Self {
        let cols = support.cols.clone();
        let len = nx + (horizon + 1) * cols.len();
        Self {
            nx,
            cols,
            with_offsets,
            len,
        }
    }

    /// Length of the build's θ.
    pub(super) fn len(&self) -> usize {
        self.len
    }

    /// θ-coefficients of one row from an x-part and, for outputs of step j, a
    /// ỹ(j)-part (a row over the full team output; only `cols` can be non-zero).
    pub(super) fn row(
        &self,
        xpart: &DVector<f64>,
        ypart: Option<(usize, DVector<f64>)>,
    ) -> DVector<f64> {
        let nyc = self.cols.len();
        let mut t = DVector::zeros(self.len);
        t.rows_mut(0, self.nx).copy_from(xpart);
        if let (true, Some((j, c))) = (self.with_offsets, ypart) {
            for (k, &col) in self.cols.iter().enumerate() {
                t[self.nx + j * nyc + k] = c[col];
            }
        }
        t
    }

    /// [`ThetaMap::row`] for several rows (a cone's selector).
    pub(super) fn rows(
        &self,
        xpart: &DMatrix<f64>,
        ypart: Option<(usize, &DMatrix<f64>)>,
    ) -> DMatrix<f64> {
        let nyc = self.cols.len();
        let mut t = DMatrix::zeros(xpart.nrows(), self.len);
        t.view_mut((0, 0), (xpart.nrows(), self.nx))
            .copy_from(xpart);
        if let (true, Some((j, c))) = (self.with_offsets, ypart) {
            for (k, &col) in self.cols.iter().enumerate() {
                t.column_mut(self.nx + j * nyc + k)
                    .copy_from(&c.column(col));
            }
        }
        t
    }

    /// The columns of θ to keep: all of x, and the ỹ entries some row uses (a DMPC
    /// subproblem's ỹ spans the whole team output, most of it irrelevant to it).
    /// Returns them and their indices in the full θ = (x, ỹ(0..N)) callers pass, where
    /// each ỹ(j) has length `ny`.
    pub(super) fn used(
        &self,
        ny: usize,
        in_use: impl Fn(usize) -> bool,
    ) -> (Vec<usize>, Vec<usize>) {
        let nyc = self.cols.len();
        let used: Vec<usize> = (0..self.len)
            .filter(|&c| c < self.nx || in_use(c))
            .collect();
        let full = used
            .iter()
            .map(|&c| match c.checked_sub(self.nx) {
                None => c,
                Some(t) => self.nx + (t / nyc) * ny + self.cols[t % nyc],
            })
            .collect();
        (used, full)
    }
}

//! Sparse matrices with a fixed pattern whose values change between solves.
//!
//! A [`PatternBuilder`] collects entries as (row, column, value) and hands out a slot per
//! entry; [`FixedCsc`] compresses them to clarabel's CSC form once and afterwards only its
//! values change, through the slots. Entries stay in the pattern even when their value is
//! zero, which is what lets clarabel update data in place (with `input_sparse_dropzeros`
//! off). Repeated (row, column) pairs are summed.

use clarabel::algebra::CscMatrix;

/// Index of one pushed entry.
pub(crate) type Slot = usize;

/// Collects the entries of a matrix before its pattern is frozen.
#[derive(Debug, Default)]
pub(crate) struct PatternBuilder {
    rows: usize,
    cols: usize,
    entries: Vec<(usize, usize, f64)>,
}

impl PatternBuilder {
    /// An empty `rows × cols` matrix.
    pub(crate) fn new(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            entries: Vec::new(),
        }
    }

    /// Adds `value` at (`row`, `col`) and returns its slot. Out-of-range indices are a bug in
    /// the assembly code and are caught by [`PatternBuilder::build`].
    pub(crate) fn push(&mut self, row: usize, col: usize, value: f64) -> Slot {
        self.entries.push((row, col, value));
        self.entries.len() - 1
    }

    /// Freezes the pattern. Returns `None` if an entry lies outside the matrix.
    pub(crate) fn build(self) -> Option<FixedCsc> {
        if self
            .entries
            .iter()
            .any(|&(r, c, _)| r >= self.rows || c >= self.cols)
        {
            return None;
        }
        let mut order: Vec<usize> = (0..self.entries.len()).collect();
        order.sort_by_key(|&i| (self.entries[i].1, self.entries[i].0));
        let mut colptr = vec![0usize; self.cols + 1];
        let mut rowval = Vec::with_capacity(order.len());
        let mut slot_to_nz = vec![0usize; order.len()];
        let mut last: Option<(usize, usize)> = None;
        for &i in &order {
            let (r, c, _) = self.entries[i];
            if last != Some((r, c)) {
                rowval.push(r);
                colptr[c + 1] += 1;
                last = Some((r, c));
            }
            slot_to_nz[i] = rowval.len() - 1;
        }
        for c in 0..self.cols {
            colptr[c + 1] += colptr[c];
        }
        let nzval = vec![0.0; rowval.len()];
        let mut m = FixedCsc {
            csc: CscMatrix::new(self.rows, self.cols, colptr, rowval, nzval),
            slot_to_nz,
            slot_values: self.entries.iter().map(|e| e.2).collect(),
        };
        m.refresh();
        Some(m)
    }
}

/// A CSC matrix with a frozen pattern and values addressed by slot.
#[derive(Debug, Clone)]
pub(crate) struct FixedCsc {
    csc: CscMatrix<f64>,
    slot_to_nz: Vec<usize>,
    slot_values: Vec<f64>,
}

impl FixedCsc {
    /// Sets the value of one slot (takes effect at the next [`FixedCsc::refresh`]).
    pub(crate) fn set(&mut self, slot: Slot, value: f64) {
        self.slot_values[slot] = value;
    }

    /// Recomputes the CSC values from the slots.
    pub(crate) fn refresh(&mut self) {
        self.csc.nzval.iter_mut().for_each(|v| *v = 0.0);
        for (slot, &nz) in self.slot_to_nz.iter().enumerate() {
            self.csc.nzval[nz] += self.slot_values[slot];
        }
    }

    /// The matrix (values as of the last refresh).
    pub(crate) fn csc(&self) -> &CscMatrix<f64> {
        &self.csc
    }

    /// The CSC values (as of the last refresh), in clarabel's order.
    pub(crate) fn values(&self) -> &[f64] {
        &self.csc.nzval
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_sorts_sums_and_updates_by_slot() {
        let mut b = PatternBuilder::new(3, 2);
        let s0 = b.push(2, 1, 5.0);
        let s1 = b.push(0, 1, 1.0);
        let s2 = b.push(1, 0, 2.0);
        let s3 = b.push(0, 1, 0.5); // repeated: summed into the same entry
        let mut m = b.build().expect("in range");
        assert_eq!(m.csc().colptr, vec![0, 1, 3]);
        assert_eq!(m.csc().rowval, vec![1, 0, 2]);
        assert_eq!(m.values(), &[2.0, 1.5, 5.0]);
        m.set(s0, 0.0);
        m.set(s1, -1.0);
        m.set(s3, 0.25);
        m.set(s2, 7.0);
        m.refresh();
        assert_eq!(m.values(), &[7.0, -0.75, 0.0]);
        assert!(m.csc().check_format().is_ok());
    }

    #[test]
    fn out_of_range_entries_are_refused() {
        let mut b = PatternBuilder::new(2, 2);
        b.push(2, 0, 1.0);
        assert!(b.build().is_none());
    }
}

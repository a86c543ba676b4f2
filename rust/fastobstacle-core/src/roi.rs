//! Step 8 of Algorithm 1: the share of a rectangular region of interest that a mask covers.

use crate::error::{check_len, Error, Result};

/// A rectangle of grid cells, half-open: rows `row_start..row_stop`, columns `col_start..col_stop`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Roi {
    pub row_start: usize,
    pub row_stop: usize,
    pub col_start: usize,
    pub col_stop: usize,
}

impl Roi {
    pub fn area(&self) -> usize {
        (self.row_stop - self.row_start) * (self.col_stop - self.col_start)
    }

    /// Checks that the rectangle is non-empty and lies inside a `rows × cols` grid.
    pub fn validate(&self, rows: usize, cols: usize) -> Result<()> {
        if self.row_start >= self.row_stop || self.col_start >= self.col_stop {
            return Err(Error::invalid(
                "roi",
                format!("is empty: rows {}..{}, cols {}..{}", self.row_start, self.row_stop, self.col_start, self.col_stop),
            ));
        }
        if self.row_stop > rows || self.col_stop > cols {
            return Err(Error::invalid(
                "roi",
                format!(
                    "rows {}..{}, cols {}..{} reach outside the {rows}×{cols} grid",
                    self.row_start, self.row_stop, self.col_start, self.col_stop
                ),
            ));
        }
        Ok(())
    }
}

/// Number of non-zero mask cells inside `roi`.
pub fn roi_count(mask: &[u8], rows: usize, cols: usize, roi: &Roi) -> Result<usize> {
    check_len("mask", mask.len(), rows, cols)?;
    roi.validate(rows, cols)?;
    Ok((roi.row_start..roi.row_stop)
        .map(|r| mask[r * cols + roi.col_start..r * cols + roi.col_stop].iter().filter(|&&m| m != 0).count())
        .sum())
}

/// Share of the ROI's cells that are non-zero in `mask`, in [0, 1].
pub fn roi_fraction(mask: &[u8], rows: usize, cols: usize, roi: &Roi) -> Result<f64> {
    Ok(roi_count(mask, rows, cols, roi)? as f64 / roi.area() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_only_inside() {
        let mut mask = vec![0u8; 6 * 5];
        mask[5 + 1] = 1; // (1, 1) inside
        mask[5 + 2] = 7; // (1, 2) inside, any non-zero counts
        mask[0] = 1; // (0, 0) outside
        let roi = Roi { row_start: 1, row_stop: 3, col_start: 1, col_stop: 4 };
        assert_eq!(roi_count(&mask, 6, 5, &roi).unwrap(), 2);
        assert!((roi_fraction(&mask, 6, 5, &roi).unwrap() - 2.0 / 6.0).abs() < 1e-15);
    }

    #[test]
    fn outside_or_empty_is_an_error() {
        let mask = vec![0u8; 4];
        assert!(roi_fraction(&mask, 2, 2, &Roi { row_start: 0, row_stop: 3, col_start: 0, col_stop: 1 }).is_err());
        assert!(roi_fraction(&mask, 2, 2, &Roi { row_start: 1, row_stop: 1, col_start: 0, col_stop: 1 }).is_err());
    }
}

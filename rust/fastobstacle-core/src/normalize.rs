//! Step 1 of Algorithm 1: depth → uint8, 0 = near, 255 = far.
//!
//! The arithmetic is done in the input's own float type, in the same order as the reference's NumPy
//! expression `((d - min) / (max - min) * 255).astype(np.uint8)`, so the bytes match it exactly.

use crate::error::{check_len, Error, Result};

/// How depth values become grey levels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Normalization {
    /// Per-frame min–max (the reference). Throws away absolute distance.
    MinMax,
    /// A fixed depth range in the input's units: `near → 0`, `far → 255`, values outside clipped.
    /// Keeps absolute distance, so a near wall and a far wall differ.
    Fixed { near: f64, far: f64 },
}

/// What normalisation found in the frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalizeInfo {
    pub min: f64,
    pub max: f64,
    /// `max == min` under min–max: the frame has no depth contrast and maps to all zeros.
    pub constant: bool,
}

macro_rules! normalize_impl {
    ($name:ident, $t:ty) => {
        /// Normalises `depth` into `out` (same length). Non-finite depth is an error.
        pub fn $name(depth: &[$t], rows: usize, cols: usize, mode: Normalization, out: &mut [u8]) -> Result<NormalizeInfo> {
            check_len("depth", depth.len(), rows, cols)?;
            check_len("out", out.len(), rows, cols)?;
            if depth.is_empty() {
                return Err(Error::shape("depth", "at least one value", "an empty array"));
            }
            // Branch-free passes over 8 independent lanes, which the compiler turns into SIMD min/max: no
            // loop-carried dependency on a single accumulator. NaN/inf set a flag (x − x is 0 exactly
            // when x is finite); the index of the bad value is searched only on failure.
            const LANES: usize = 8;
            let mut lo8 = [<$t>::INFINITY; LANES];
            let mut hi8 = [<$t>::NEG_INFINITY; LANES];
            let mut bad8 = [false; LANES];
            let chunks = depth.chunks_exact(LANES);
            let tail = chunks.remainder();
            for ch in chunks {
                for k in 0..LANES {
                    let d = ch[k];
                    lo8[k] = if d < lo8[k] { d } else { lo8[k] };
                    hi8[k] = if d > hi8[k] { d } else { hi8[k] };
                    bad8[k] |= (d - d) != 0.0;
                }
            }
            let mut bad = bad8.iter().any(|&b| b);
            let mut lo = lo8.iter().copied().fold(<$t>::INFINITY, |a, d| if d < a { d } else { a });
            let mut hi = hi8.iter().copied().fold(<$t>::NEG_INFINITY, |a, d| if d > a { d } else { a });
            for &d in tail {
                lo = if d < lo { d } else { lo };
                hi = if d > hi { d } else { hi };
                bad |= (d - d) != 0.0;
            }
            if bad {
                let index = depth.iter().position(|d| !d.is_finite()).unwrap_or(0);
                return Err(Error::NonFinite { name: "depth", index });
            }
            match mode {
                Normalization::MinMax => {
                    let span = hi - lo;
                    if span == 0.0 {
                        out.fill(0);
                        return Ok(NormalizeInfo { min: lo as f64, max: hi as f64, constant: true });
                    }
                    for (o, &d) in out.iter_mut().zip(depth) {
                        // Truncation, not rounding, as NumPy's astype does. The value is within [0, 255], so
                        // going through i32 (a plain SIMD conversion) gives the same byte as a direct cast.
                        *o = (((d - lo) / span * 255.0) as i32) as u8;
                    }
                }
                Normalization::Fixed { near, far } => {
                    if !(near.is_finite() && far.is_finite() && far > near) {
                        return Err(Error::invalid("depth_range", format!("needs finite near < far, got ({near}, {far})")));
                    }
                    let (near, span) = (near as $t, (far - near) as $t);
                    for (o, &d) in out.iter_mut().zip(depth) {
                        let x = ((d - near) / span).clamp(0.0, 1.0);
                        *o = ((x * 255.0) as i32) as u8;
                    }
                }
            }
            Ok(NormalizeInfo { min: lo as f64, max: hi as f64, constant: false })
        }
    };
}

normalize_impl!(normalize_f32, f32);
normalize_impl!(normalize_f64, f64);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minmax_maps_extremes_to_0_and_255_and_truncates() {
        let d = [1.0f32, 2.0, 3.0, 1.5];
        let mut out = [0u8; 4];
        let info = normalize_f32(&d, 2, 2, Normalization::MinMax, &mut out).unwrap();
        assert_eq!(out, [0, 127, 255, 63]); // 127.5 → 127, 63.75 → 63
        assert!(!info.constant);
    }

    #[test]
    fn constant_map_is_flagged_and_zero() {
        let d = [4.0f64; 6];
        let mut out = [9u8; 6];
        let info = normalize_f64(&d, 2, 3, Normalization::MinMax, &mut out).unwrap();
        assert!(info.constant);
        assert_eq!(out, [0; 6]);
    }

    #[test]
    fn fixed_range_clips() {
        let d = [-1.0f32, 0.0, 5.0, 10.0, 20.0, 2.5];
        let mut out = [0u8; 6];
        normalize_f32(&d, 1, 6, Normalization::Fixed { near: 0.0, far: 10.0 }, &mut out).unwrap();
        assert_eq!(out, [0, 0, 127, 255, 255, 63]);
    }

    #[test]
    fn nan_is_reported_with_its_index() {
        let d = [0.0f32, 1.0, f32::NAN];
        let mut out = [0u8; 3];
        assert_eq!(normalize_f32(&d, 1, 3, Normalization::MinMax, &mut out), Err(Error::NonFinite { name: "depth", index: 2 }));
    }
}

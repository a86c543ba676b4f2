//! Bilinear downscaling of uint8 images, bit-exact with `cv2.resize(..., interpolation=cv2.INTER_LINEAR)`.
//!
//! OpenCV resizes 8-bit images in fixed point: per output column and row it computes the source index and
//! the fractional position in single precision, turns the two weights into 11-bit integers
//! (`round(w · 2048)`), sums each row horizontally in `int`, and combines two rows with the rounding of its
//! vector path: `((h0 >> 4) · b0 >> 16) + ((h1 >> 4) · b1 >> 16)`, then `(x + 2) >> 2`, saturated. We do
//! the same steps; the parity tests compare against cv2 on hundreds of random sizes.

use crate::error::{check_len, Error, Result};

const COEF_BITS: u32 = 11;
const COEF_SCALE: f32 = (1 << COEF_BITS) as f32;

/// Source index and the two fixed-point weights of each output position along one axis.
fn axis_table(src: usize, dst: usize) -> Vec<(usize, i32, i32)> {
    // OpenCV's scale: the inverse of the double ratio dst/src.
    let scale = 1.0 / (dst as f64 / src as f64);
    (0..dst)
        .map(|d| {
            let mut f = ((d as f64 + 0.5) * scale - 0.5) as f32;
            let mut s = f.floor() as isize;
            f -= s as f32;
            if s < 0 {
                f = 0.0;
                s = 0;
            }
            if s >= src as isize - 1 {
                f = 0.0;
                s = src as isize - 1;
            }
            // saturate_cast<short>(float) rounds half to even.
            let w0 = ((1.0f32 - f) * COEF_SCALE).round_ties_even() as i32;
            let w1 = (f * COEF_SCALE).round_ties_even() as i32;
            (s as usize, w0, w1)
        })
        .collect()
}

/// Resizes `src` (`rows × cols`, row-major) into `dst` (`out_rows × out_cols`). Any sizes ≥ 1 are
/// allowed; the bit-exact guarantee against OpenCV is tested for downscaling and equal size.
pub fn resize_bilinear_u8(src: &[u8], rows: usize, cols: usize, dst: &mut [u8], out_rows: usize, out_cols: usize) -> Result<()> {
    check_len("src", src.len(), rows, cols)?;
    check_len("dst", dst.len(), out_rows, out_cols)?;
    if rows == 0 || cols == 0 || out_rows == 0 || out_cols == 0 {
        return Err(Error::shape("src", "non-empty source and target sizes", format!("{rows}×{cols} → {out_rows}×{out_cols}")));
    }
    let xt = axis_table(cols, out_cols);
    let yt = axis_table(rows, out_rows);
    let horizontal = |r: usize, buf: &mut [i32]| {
        let row = &src[r * cols..(r + 1) * cols];
        for (o, &(s, a0, a1)) in buf.iter_mut().zip(&xt) {
            let s1 = (s + 1).min(cols - 1);
            *o = row[s] as i32 * a0 + row[s1] as i32 * a1;
        }
    };
    let mut h0 = vec![0i32; out_cols];
    let mut h1 = vec![0i32; out_cols];
    let mut have: (usize, usize) = (usize::MAX, usize::MAX);
    for (dy, &(sy, b0, b1)) in yt.iter().enumerate() {
        let sy1 = (sy + 1).min(rows - 1);
        // Reuse horizontally resized rows from the previous output row where possible.
        if have.0 != sy {
            if have.1 == sy {
                std::mem::swap(&mut h0, &mut h1);
            } else {
                horizontal(sy, &mut h0);
            }
        }
        if have.1 != sy1 || have.0 != sy {
            horizontal(sy1, &mut h1);
        }
        have = (sy, sy1);
        let out = &mut dst[dy * out_cols..(dy + 1) * out_cols];
        for ((o, &a), &b) in out.iter_mut().zip(&h0).zip(&h1) {
            let v = (((a >> 4) * b0) >> 16) + (((b >> 4) * b1) >> 16);
            *o = ((v + 2) >> 2).clamp(0, 255) as u8;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_halving_averages_four_pixels() {
        let src = [0u8, 10, 20, 30, 40, 50, 60, 70];
        let mut dst = [0u8; 2];
        resize_bilinear_u8(&src, 2, 4, &mut dst, 1, 2).unwrap();
        // (0 + 10 + 40 + 50 + 2) / 4 = 25, (20 + 30 + 60 + 70 + 2) / 4 = 45
        assert_eq!(dst, [25, 45]);
    }

    #[test]
    fn identity_size_copies() {
        let src: Vec<u8> = (0..35).map(|i| (i * 7) as u8).collect();
        let mut dst = vec![0u8; 35];
        resize_bilinear_u8(&src, 5, 7, &mut dst, 5, 7).unwrap();
        assert_eq!(src, dst);
    }

    #[test]
    fn constant_image_stays_constant() {
        let src = vec![201u8; 240 * 320];
        let mut dst = vec![0u8; 80 * 60];
        resize_bilinear_u8(&src, 240, 320, &mut dst, 80, 60).unwrap();
        assert!(dst.iter().all(|&v| v == 201));
    }
}

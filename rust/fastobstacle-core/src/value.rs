//! Pixel value types the kernels accept, and how each becomes the `f64` that distance tests use.

/// A grid cell value. Conversion to `f64` is exact for every implementor, so feature vectors built from it
/// equal those a NumPy reference builds with `astype(np.float64)`.
pub trait GridValue: Copy + Send + Sync + 'static {
    fn to_f64(self) -> f64;
    /// Whether the value is finite (always true for integers).
    fn is_finite_value(self) -> bool;
}

macro_rules! int_value {
    ($($t:ty),*) => {$(
        impl GridValue for $t {
            #[inline(always)]
            fn to_f64(self) -> f64 { self as f64 }
            #[inline(always)]
            fn is_finite_value(self) -> bool { true }
        }
    )*};
}
int_value!(u8, u16);

impl GridValue for f32 {
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn is_finite_value(self) -> bool {
        self.is_finite()
    }
}

impl GridValue for f64 {
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn is_finite_value(self) -> bool {
        self.is_finite()
    }
}

/// Index of the first non-finite value, if any.
pub fn first_non_finite<T: GridValue>(values: &[T]) -> Option<usize> {
    values.iter().position(|v| !v.is_finite_value())
}

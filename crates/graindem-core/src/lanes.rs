//! Numbers the contact laws are written over: one `f64`, or [`Lanes`] of several contacts
//! computed side by side (the pair loop's vector path). Branches of a contact law are written
//! as selects, so one law serves both and gives the same bits lane by lane: every lane
//! operation is the IEEE operation of the scalar (Rust never fuses a multiply and an add).
use std::ops::{Add, AddAssign, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// A number, or a vector of numbers handled lane-wise.
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self> + AddAssign
{
    /// A truth value per lane.
    type Mask: Copy + BitAnd<Output = Self::Mask> + BitOr<Output = Self::Mask> + Not<Output = Self::Mask>;
    fn splat(x: f64) -> Self;
    fn sqrt(self) -> Self;
    /// `f64::max` / `f64::min` lane-wise (a NaN lane takes the other operand).
    fn max(self, other: Self) -> Self;
    fn min(self, other: Self) -> Self;
    fn gt(self, other: Self) -> Self::Mask;
    fn ne(self, other: Self) -> Self::Mask;
    /// `a` where `m` holds, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
}

impl Real for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        f64::max(self, other)
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        f64::min(self, other)
    }
    #[inline(always)]
    fn gt(self, other: Self) -> bool {
        self > other
    }
    #[inline(always)]
    fn ne(self, other: Self) -> bool {
        self != other
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
}

/// Lanes per vector of the pair loop: four f64 fill one AVX register.
pub const WIDTH: usize = 4;

/// [`WIDTH`] numbers, one per contact.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Lanes(pub [f64; WIDTH]);

/// One truth value per lane.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LaneMask(pub [bool; WIDTH]);

impl Lanes {
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Lanes(self.0.map(f))
    }
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        Lanes(std::array::from_fn(|l| f(self.0[l], o.0[l])))
    }
    #[inline(always)]
    fn test(self, o: Self, f: impl Fn(f64, f64) -> bool) -> LaneMask {
        LaneMask(std::array::from_fn(|l| f(self.0[l], o.0[l])))
    }
}

macro_rules! lane_op {
    ($trait:ident, $method:ident, $op:tt) => {
        impl $trait for Lanes {
            type Output = Lanes;
            #[inline(always)]
            fn $method(self, o: Lanes) -> Lanes {
                self.zip(o, |a, b| a $op b)
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);
lane_op!(Div, div, /);

impl Neg for Lanes {
    type Output = Lanes;
    #[inline(always)]
    fn neg(self) -> Lanes {
        self.map(|a| -a)
    }
}

impl AddAssign for Lanes {
    #[inline(always)]
    fn add_assign(&mut self, o: Lanes) {
        *self = *self + o;
    }
}

impl BitAnd for LaneMask {
    type Output = LaneMask;
    #[inline(always)]
    fn bitand(self, o: LaneMask) -> LaneMask {
        LaneMask(std::array::from_fn(|l| self.0[l] & o.0[l]))
    }
}

impl BitOr for LaneMask {
    type Output = LaneMask;
    #[inline(always)]
    fn bitor(self, o: LaneMask) -> LaneMask {
        LaneMask(std::array::from_fn(|l| self.0[l] | o.0[l]))
    }
}

impl Not for LaneMask {
    type Output = LaneMask;
    #[inline(always)]
    fn not(self) -> LaneMask {
        LaneMask(self.0.map(|a| !a))
    }
}

impl Real for Lanes {
    type Mask = LaneMask;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Lanes([x; WIDTH])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.zip(o, f64::max)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        self.zip(o, f64::min)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> LaneMask {
        self.test(o, |a, b| a > b)
    }
    #[inline(always)]
    fn ne(self, o: Self) -> LaneMask {
        self.test(o, |a, b| a != b)
    }
    #[inline(always)]
    fn select(m: LaneMask, a: Self, b: Self) -> Self {
        Lanes(std::array::from_fn(|l| if m.0[l] { a.0[l] } else { b.0[l] }))
    }
}

/// Lanes from one number per lane.
#[inline(always)]
pub(crate) fn lanes(f: impl Fn(usize) -> f64) -> Lanes {
    Lanes(std::array::from_fn(f))
}

/// A vector (or quaternion) of lanes from one per lane.
#[inline(always)]
pub(crate) fn vec_lanes<const N: usize>(f: impl Fn(usize) -> [f64; N]) -> [Lanes; N] {
    let v: [[f64; N]; WIDTH] = std::array::from_fn(f);
    std::array::from_fn(|c| lanes(|l| v[l][c]))
}

/// Lane l of a vector (or quaternion) of lanes.
#[inline(always)]
pub(crate) fn lane_of<const N: usize>(v: [Lanes; N], l: usize) -> [f64; N] {
    std::array::from_fn(|c| v[c].0[l])
}

/// `f()` compiled for AVX2 where the CPU has it (it is inlined into a function that enables
/// it), else as built. Lanes then take one register, not two. The operations are the same
/// IEEE ones either way (Rust fuses no multiply with an add), so the bits are too. Pass a
/// closure marked `#[inline(always)]`, or it may stay a call compiled without AVX2. Profiles
/// show each such pass as `on_avx2::avx2`, under its caller.
#[inline(always)]
pub(crate) fn on_avx2<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if use_avx2() {
        #[target_feature(enable = "avx2")]
        fn avx2<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { avx2(f) };
    }
    f()
}

/// Tests set this to run the portable build of the passes, whose bits they compare with AVX2's.
#[cfg(test)]
pub(crate) static PORTABLE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Whether the passes are to run their AVX2 build: the CPU has it (and no test asks for the
/// portable one).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) fn use_avx2() -> bool {
    #[cfg(test)]
    if PORTABLE.load(std::sync::atomic::Ordering::Relaxed) {
        return false;
    }
    std::arch::is_x86_feature_detected!("avx2")
}

/// Lane-wise select of a vector.
#[inline(always)]
pub fn select3<T: Real>(m: T::Mask, a: [T; 3], b: [T; 3]) -> [T; 3] {
    [T::select(m, a[0], b[0]), T::select(m, a[1], b[1]), T::select(m, a[2], b[2])]
}

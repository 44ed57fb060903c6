//! Which instruction set the vectorised kernels run at: the widest the CPU
//! has, detected at run time, or one a test names with [`with_level`], so
//! that each level the host supports can be checked against the scalar path
//! (a host otherwise exercises only its best level). The dense layers are
//! faer's, which dispatches on its own.

use std::cell::Cell;

/// An instruction-set level of the kernels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// No SIMD: one lane.
    Scalar,
    /// x86-64-v3: AVX2 and FMA, 8 f32 lanes.
    #[cfg(target_arch = "x86_64")]
    V3,
    /// x86-64-v4: AVX-512, 16 f32 lanes.
    #[cfg(target_arch = "x86_64")]
    V4,
}

impl Level {
    /// Every level this CPU runs, scalar first and the widest last.
    pub fn supported() -> Vec<Level> {
        let mut levels = vec![Level::Scalar];
        #[cfg(target_arch = "x86_64")]
        {
            if pulp::x86::V3::try_new().is_some() {
                levels.push(Level::V3);
            }
            if pulp::x86::V4::try_new().is_some() {
                levels.push(Level::V4);
            }
        }
        levels
    }
}

thread_local! {
    static FORCED: Cell<Option<Level>> = const { Cell::new(None) };
}

/// Runs `f` with this thread's kernels at `level` (the widest supported
/// level where the CPU lacks it); other threads, rayon's workers included,
/// keep the widest level.
pub fn with_level<R>(level: Level, f: impl FnOnce() -> R) -> R {
    struct Restore(Option<Level>);
    impl Drop for Restore {
        fn drop(&mut self) {
            FORCED.set(self.0);
        }
    }
    let _restore = Restore(FORCED.replace(Some(level)));
    f()
}

/// Runs `op` at this thread's level: the one [`with_level`] set, else the widest the CPU has.
#[inline(always)]
pub fn dispatch<Op: pulp::WithSimd>(op: Op) -> Op::Output {
    use pulp::Simd;
    match FORCED.get() {
        Some(Level::Scalar) => Simd::vectorize(pulp::Scalar::new(), op),
        #[cfg(target_arch = "x86_64")]
        Some(Level::V3) => match pulp::x86::V3::try_new() {
            Some(simd) => Simd::vectorize(simd, op),
            None => pulp::Arch::new().dispatch(op),
        },
        #[cfg(target_arch = "x86_64")]
        Some(Level::V4) => match pulp::x86::V4::try_new() {
            Some(simd) => Simd::vectorize(simd, op),
            None => pulp::Arch::new().dispatch(op),
        },
        None => pulp::Arch::new().dispatch(op),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The f32 lanes of the level an op is compiled for.
    struct Lanes;
    impl pulp::WithSimd for Lanes {
        type Output = usize;
        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, _simd: S) -> usize {
            S::F32_LANES
        }
    }

    #[test]
    fn a_forced_level_is_the_level_the_kernels_run_at_and_is_undone_after() {
        let widest = dispatch(Lanes);
        for level in Level::supported() {
            let lanes = with_level(level, || dispatch(Lanes));
            let expected = match level {
                Level::Scalar => 1,
                #[cfg(target_arch = "x86_64")]
                Level::V3 => 8,
                #[cfg(target_arch = "x86_64")]
                Level::V4 => 16,
            };
            assert_eq!(lanes, expected, "{level:?}");
        }
        assert_eq!(dispatch(Lanes), widest);
        // Undone on unwinding too.
        let _ = std::panic::catch_unwind(|| with_level(Level::Scalar, || panic!("inside")));
        assert_eq!(dispatch(Lanes), widest);
    }
}

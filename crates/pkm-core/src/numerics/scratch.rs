//! Zeroed work buffers for the per-step paths: on the stack up to [`STACK`] values (only
//! the values asked for are written, so a short buffer costs a short fill, not a
//! kilobyte `memset`), on the heap beyond.

use std::mem::MaybeUninit;

/// Values a buffer holds on the stack.
pub const STACK: usize = 64;

/// Runs `f` on `len` zeros: on the stack if `len` ≤ [`STACK`], else on the heap.
#[inline]
pub fn with_zeros<R>(len: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    if len > STACK {
        return f(&mut vec![0.0; len]);
    }
    let mut stack = [MaybeUninit::<f64>::uninit(); STACK];
    let buf = &mut stack[..len];
    for v in buf.iter_mut() {
        v.write(0.0);
    }
    // SAFETY: every one of the `len` values was written just above, and MaybeUninit<f64>
    // has the layout of f64.
    let buf = unsafe { &mut *(buf as *mut [MaybeUninit<f64>] as *mut [f64]) };
    f(buf)
}

/// [`with_zeros`] for two buffers at once.
#[inline]
pub fn with_two_zeros<R>(a: usize, b: usize, f: impl FnOnce(&mut [f64], &mut [f64]) -> R) -> R {
    with_zeros(a + b, |buf| {
        let (x, y) = buf.split_at_mut(a);
        f(x, y)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_are_zeros_of_the_length_asked_on_the_stack_and_the_heap() {
        for len in [0, 1, 9, STACK, STACK + 1, 300] {
            let (n, all_zero) = with_zeros(len, |b| {
                let z = b.iter().all(|v| v.to_bits() == 0);
                b.fill(7.0);
                (b.len(), z)
            });
            assert_eq!((n, all_zero), (len, true), "len {len}");
        }
        // A second buffer after a first that was written: zeros again.
        with_zeros(5, |b| b.fill(1.0));
        assert!(with_zeros(5, |b| b.iter().all(|v| *v == 0.0)));
        let lens = with_two_zeros(3, 70, |x, y| (x.len(), y.len()));
        assert_eq!(lens, (3, 70));
    }
}

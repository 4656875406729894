//! Where two independent tasks of a network's pass run: side by side on the threads of the
//! rayon pool, or one after the other on the calling thread, for work too small to pay for
//! waking a second thread. Either way the numbers are the same.

/// How a pass runs its independent products; passed in by the caller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Par {
    /// One after the other on the calling thread.
    InOrder,
    /// `rayon::join` (no allocation per call).
    Pool,
}

impl Par {
    /// `a` ‖ `b`, or `a` then `b`.
    pub fn join<A: Send, B: Send>(self, a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
        match self {
            Self::InOrder => (a(), b()),
            Self::Pool => rayon::join(a, b),
        }
    }
}

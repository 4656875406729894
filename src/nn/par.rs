//! Where independent tasks run: side by side on the threads of the rayon pool (`join`), or
//! one after the other on the calling thread inside `in_order`, for work too small to pay
//! for waking a second thread. Either way the numbers are the same.

use std::cell::Cell;

thread_local! {
    static IN_ORDER: Cell<bool> = const { Cell::new(false) };
}

/// `a` ‖ `b` (`rayon::join`: no allocation per call), or `a` then `b` inside `in_order`.
pub fn join<A: Send, B: Send>(a: impl FnOnce() -> A + Send, b: impl FnOnce() -> B + Send) -> (A, B) {
    if IN_ORDER.get() { (a(), b()) } else { rayon::join(a, b) }
}

/// `f` with the `join`s it makes on this thread run in order when `on`.
pub fn in_order<R>(on: bool, f: impl FnOnce() -> R) -> R {
    let before = IN_ORDER.replace(on);
    let r = f();
    IN_ORDER.set(before);
    r
}

//! Containing panics of third-party decoders fed bytes we do not trust: the `mcap` crate's
//! chunk and record parsers (a damaged recording, [`crate::record`]) and crazyflie-lib's log
//! packet decoder (a malformed telemetry packet, [`crate::mission::telemetry`]).
//!
//! Our own code checks what it can before calling them; this is the last line for what we did
//! not foresee. [`guarded`] runs a closure and [`Guarded`] polls a future with the panic caught
//! and turned into an error message, and the process's panic hook kept quiet for *that* panic
//! only (the hook in place is wrapped once, on first use, and still called for every panic
//! outside guarded code and on every other thread), so a contained decoder bug shows as one
//! clear warning, not a backtrace in the middle of the console.

use std::cell::Cell;
use std::future::Future;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::pin::Pin;
use std::sync::Once;
use std::task::{Context, Poll};

thread_local! {
    /// True while this thread runs guarded code: its panics are caught and reported there.
    static QUIET: Cell<bool> = const { Cell::new(false) };
}

fn install_hook() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(Cell::get) {
                previous(info);
            }
        }));
    });
}

fn message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

/// Run `f`; a panic inside it becomes `Err(panic message)`.
pub fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    install_hook();
    let was = QUIET.with(|q| q.replace(true));
    let result = catch_unwind(AssertUnwindSafe(f));
    QUIET.with(|q| q.set(was));
    result.map_err(|payload| message(payload.as_ref()))
}

/// A future whose panics become `Err(panic message)` (see [`guard`]).
pub struct Guarded<F> {
    inner: Pin<Box<F>>,
}

/// Poll `future` with its panics contained: it resolves to `Ok(output)`, or `Err(message)`
/// when a poll panicked (the future is then dropped unfinished). Only for futures whose
/// state is not shared with code that goes on using it half-updated.
pub fn guard<F: Future>(future: F) -> Guarded<F> {
    Guarded {
        inner: Box::pin(future),
    }
}

impl<F: Future> Future for Guarded<F> {
    type Output = Result<F::Output, String>;

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let inner = self.inner.as_mut();
        match guarded(move || inner.poll(cx)) {
            Ok(Poll::Ready(v)) => Poll::Ready(Ok(v)),
            Ok(Poll::Pending) => Poll::Pending,
            Err(e) => Poll::Ready(Err(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_becomes_an_error_and_values_pass() {
        let r: Result<(), String> = guarded(|| panic!("boom {}", 7));
        assert_eq!(r.unwrap_err(), "boom 7");
        assert_eq!(guarded(|| 7).unwrap(), 7);
        // Nested: the inner guard catches, the outer sees a value.
        assert_eq!(guarded(|| guarded(|| panic!("inner")).is_err()), Ok(true));
    }

    #[tokio::test]
    async fn a_panicking_future_resolves_to_an_error() {
        let r = guard(async {
            tokio::task::yield_now().await;
            let v: Vec<u8> = Vec::new();
            v[3]
        })
        .await;
        assert!(r.unwrap_err().contains("index out of bounds"));
        assert_eq!(guard(async { 5 }).await, Ok(5));
    }
}

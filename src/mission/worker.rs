//! A dedicated OS thread for expensive work (the MPC solve), fed "latest wins": a new request
//! replaces one that has not started yet, because a stale plan is worse than none. The mission
//! task never blocks on it in real time — it polls for the result at its next tick — and in
//! virtual time (tests, `--fast`) it waits for the result, so a solve takes no simulated time.

use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

struct Slot<Req, Out> {
    request: Option<(u64, Req)>,
    result: Option<(u64, Out)>,
    busy: bool,
    shutdown: bool,
    /// The thread has ended (a job panicked, or shutdown): nobody will answer.
    dead: bool,
}

struct Shared<Req, Out> {
    slot: Mutex<Slot<Req, Out>>,
    wake: Condvar,
}

/// Handle to the worker thread. Dropping it stops the thread after its current job.
pub struct Worker<Req, Out> {
    shared: Arc<Shared<Req, Out>>,
    thread: Option<JoinHandle<()>>,
    next_id: u64,
}

impl<Req: Send + 'static, Out: Send + 'static> Worker<Req, Out> {
    /// Start a thread named `name` that runs `job` on each request.
    pub fn spawn(name: &str, mut job: impl FnMut(Req) -> Out + Send + 'static) -> Self {
        let shared = Arc::new(Shared {
            slot: Mutex::new(Slot {
                request: None,
                result: None,
                busy: false,
                shutdown: false,
                dead: false,
            }),
            wake: Condvar::new(),
        });
        let worker_shared = shared.clone();
        let thread = std::thread::Builder::new()
            .name(name.to_string())
            .spawn(move || {
                // Marks the slot dead when the thread ends, also while a panic unwinds, so
                // a waiter is woken at once instead of waiting out its timeout.
                struct Obituary<Req, Out>(Arc<Shared<Req, Out>>);
                impl<Req, Out> Drop for Obituary<Req, Out> {
                    fn drop(&mut self) {
                        lock(&self.0.slot).dead = true;
                        self.0.wake.notify_all();
                    }
                }
                let _obituary = Obituary(worker_shared.clone());
                loop {
                    let (id, req) = {
                        let mut slot = lock(&worker_shared.slot);
                        loop {
                            if slot.shutdown {
                                return;
                            }
                            if let Some(r) = slot.request.take() {
                                slot.busy = true;
                                break r;
                            }
                            slot = worker_shared
                                .wake
                                .wait(slot)
                                .unwrap_or_else(|p| p.into_inner());
                        }
                    };
                    let out = job(req);
                    let mut slot = lock(&worker_shared.slot);
                    slot.busy = false;
                    slot.result = Some((id, out));
                    worker_shared.wake.notify_all();
                }
            })
            .ok();
        Self {
            shared,
            thread,
            next_id: 0,
        }
    }

    /// Submit a request, replacing any request not yet started. Returns its id.
    pub fn submit(&mut self, req: Req) -> u64 {
        self.next_id += 1;
        let id = self.next_id;
        let mut slot = lock(&self.shared.slot);
        slot.request = Some((id, req));
        self.shared.wake.notify_all();
        id
    }

    /// Take a finished result, if any (never blocks).
    pub fn try_take(&self) -> Option<(u64, Out)> {
        lock(&self.shared.slot).result.take()
    }

    /// Wait up to `timeout` for the result of request `id` (older results are discarded).
    pub fn wait_for(&self, id: u64, timeout: Duration) -> Option<Out> {
        let deadline = std::time::Instant::now() + timeout;
        let mut slot = lock(&self.shared.slot);
        loop {
            if let Some((rid, out)) = slot.result.take() {
                if rid == id {
                    return Some(out);
                }
                if rid > id {
                    slot.result = Some((rid, out));
                    return None;
                }
            }
            let now = std::time::Instant::now();
            if now >= deadline || slot.dead || (!slot.busy && slot.request.is_none()) {
                return None;
            }
            slot = self
                .shared
                .wake
                .wait_timeout(slot, deadline - now)
                .map(|(g, _)| g)
                .unwrap_or_else(|p| p.into_inner().0);
        }
    }

    /// True while a job runs or waits.
    pub fn is_busy(&self) -> bool {
        let slot = lock(&self.shared.slot);
        slot.busy || slot.request.is_some()
    }

    /// False if the thread could not be started or has died (a job panicked).
    pub fn is_alive(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished()) && !lock(&self.shared.slot).dead
    }
}

impl<Req, Out> Drop for Worker<Req, Out> {
    fn drop(&mut self) {
        lock(&self.shared.slot).shutdown = true;
        self.shared.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latest_request_wins_and_results_carry_their_id() {
        let gate = Arc::new((Mutex::new(false), Condvar::new()));
        let g = gate.clone();
        let ran = Arc::new(Mutex::new(Vec::new()));
        let r = ran.clone();
        let mut w = Worker::spawn("test-worker", move |x: u32| {
            r.lock().unwrap().push(x);
            if x == 1 {
                // Hold the first job until the test has queued two more.
                let (m, c) = &*g;
                let mut open = m.lock().unwrap();
                while !*open {
                    open = c.wait(open).unwrap();
                }
            }
            x * 10
        });
        let _first = w.submit(1);
        while !w.is_busy() {}
        std::thread::sleep(Duration::from_millis(20));
        let _second = w.submit(2);
        let third = w.submit(3); // replaces 2, which never runs
        {
            let (m, c) = &*gate;
            *m.lock().unwrap() = true;
            c.notify_all();
        }
        // The first result is superseded by the third; waiting for the newest gets it.
        assert_eq!(w.wait_for(third, Duration::from_secs(5)), Some(30));
        assert_eq!(
            *ran.lock().unwrap(),
            vec![1, 3],
            "request 2 was replaced before it ran"
        );
        assert!(w.try_take().is_none());
        assert!(w.is_alive());
    }

    #[test]
    fn a_panicking_job_is_reported_as_dead_not_hung() {
        let mut w = Worker::spawn("test-panics", |_: ()| -> u8 { panic!("solver bug") });
        let id = w.submit(());
        assert_eq!(w.wait_for(id, Duration::from_millis(500)), None);
        // The panic hook may still be printing (a backtrace under RUST_BACKTRACE=1 takes a
        // while to symbolise): the thread is dead once it is done, not at a fixed instant.
        let until = std::time::Instant::now() + Duration::from_secs(20);
        while w.is_alive() && std::time::Instant::now() < until {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(!w.is_alive());
    }
}

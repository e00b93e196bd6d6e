//! CPU time of the calling thread, s: how much work the planner (or one ADMM agent) did,
//! independent of how many other threads shared the cores meanwhile. In real time the time
//! budget is checked on the wall clock and this is what the reports and benchmarks add to it;
//! in virtual time ([`ThreadCpuClock`]) the budget itself is measured on it.

/// The calling thread's CPU time as a planner [`super::Clock`]: the time budget and the
/// solvers' deadlines measured in work done rather than wall time, so a flight on virtual time
/// (`--fast`, tests, the soak) does not change with what else the machine runs. Read on the
/// thread that plans (the planner's worker thread); where no per-thread CPU clock exists it
/// falls back to the wall clock.
#[derive(Debug, Default)]
pub struct ThreadCpuClock {
    wall: super::WallClock,
}

impl super::Clock for ThreadCpuClock {
    fn now_s(&self) -> f64 {
        if cfg!(unix) {
            thread_cpu_s()
        } else {
            self.wall.now_s()
        }
    }
}

/// Seconds of CPU time used by the calling thread since it started (monotonic per thread).
#[cfg(unix)]
pub(crate) fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec and the clock id is a constant the C
    // library knows; clock_gettime only writes into `ts`.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        0.0
    }
}

/// Without a per-thread CPU clock, CPU time is not measured (reported as zero).
#[cfg(not(unix))]
pub(crate) fn thread_cpu_s() -> f64 {
    0.0
}

#[cfg(test)]
mod tests {
    #[test]
    fn thread_cpu_time_advances_with_work() {
        let t0 = super::thread_cpu_s();
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
        std::hint::black_box(x);
        assert!(super::thread_cpu_s() > t0);
    }
}

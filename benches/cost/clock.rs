//! The CPU time of the benchmark's thread as a criterion measurement: on a loaded machine the
//! wall clock also counts the time the thread waited for a core, the thread's CPU time does not.
//! `BENCH_CLOCK=cpu cargo bench --bench cost` measures with it (benchmarks/bench.py runs both).

use criterion::measurement::{Measurement, ValueFormatter, WallTime};

/// Nanoseconds of CPU time the calling thread has used.
#[cfg(unix)]
fn thread_cpu_ns() -> u64 {
    let mut now = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec to write into; the clock exists on every unix criterion runs on.
    let status = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut now) };
    assert_eq!(status, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    now.tv_sec as u64 * 1_000_000_000 + now.tv_nsec as u64
}

/// Elsewhere the wall clock stands in (and says so by its name in the report).
#[cfg(not(unix))]
fn thread_cpu_ns() -> u64 {
    use std::sync::OnceLock;
    static START: OnceLock<std::time::Instant> = OnceLock::new();
    START
        .get_or_init(std::time::Instant::now)
        .elapsed()
        .as_nanos() as u64
}

/// Criterion's measurement of the thread's CPU time, in nanoseconds, shown as durations.
pub struct CpuTime {
    wall: WallTime,
}

impl CpuTime {
    pub fn new() -> Self {
        CpuTime { wall: WallTime }
    }
}

impl Measurement for CpuTime {
    type Intermediate = u64;
    type Value = u64;

    fn start(&self) -> u64 {
        thread_cpu_ns()
    }

    fn end(&self, start: u64) -> u64 {
        thread_cpu_ns().saturating_sub(start)
    }

    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }

    fn zero(&self) -> u64 {
        0
    }

    fn to_f64(&self, value: &u64) -> f64 {
        *value as f64
    }

    fn formatter(&self) -> &dyn ValueFormatter {
        // Nanoseconds either way: the wall clock's formatter shows them as durations.
        self.wall.formatter()
    }
}

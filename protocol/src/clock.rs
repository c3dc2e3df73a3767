//! One clock for every process of a run: `CLOCK_MONOTONIC`, shared by all processes on a
//! machine, so a timestamp taken in one process can be subtracted from one taken in
//! another (latencies across processes).

/// Nanoseconds of `CLOCK_MONOTONIC`.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    debug_assert_eq!(rc, 0);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Microseconds from `from_ns` to `to_ns` (negative if `to` is earlier).
pub fn us_between(from_ns: u64, to_ns: u64) -> f64 {
    (to_ns as i128 - from_ns as i128) as f64 / 1e3
}

static THIS_HOST: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

/// Sets the host this process runs on (its index in the run's hosts file; 0 on a single
/// host), once at start. Every header that carries a clock stamp or a pid carries it.
pub fn set_this_host(host: u32) {
    THIS_HOST.store(host, std::sync::atomic::Ordering::Relaxed);
}

/// The host this process runs on (see [`set_this_host`]).
pub fn this_host() -> u32 {
    THIS_HOST.load(std::sync::atomic::Ordering::Relaxed)
}

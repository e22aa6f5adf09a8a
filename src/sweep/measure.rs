//! What the operating system says about the process: CPU time, and the peak resident set
//! size with a reset before each run.
//!
//! - CPU time: `getrusage(RUSAGE_SELF)`, user + system time of all the process's threads
//!   (rayon's workers included). Unix only; `None` elsewhere.
//! - Peak memory: Linux keeps the high-water mark of the resident set (`VmHWM` in
//!   `/proc/self/status`); writing `5` to `/proc/self/clear_refs` resets it to the current
//!   resident size (Linux ≥ 4.0). A run's process peak is therefore the `VmHWM` read after the
//!   run, if the reset before it succeeded. Elsewhere, or when the reset is refused, there is
//!   no per-run peak and the caller records `None` with a note why.

/// CPU time (user + system) the process has used so far, seconds.
pub(crate) fn process_cpu_time_s() -> Option<f64> {
    #[cfg(unix)]
    {
        // SAFETY: getrusage writes into the zeroed struct we own; RUSAGE_SELF is valid.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
        if rc != 0 {
            return None;
        }
        let secs = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
        Some(secs(usage.ru_utime) + secs(usage.ru_stime))
    }
    #[cfg(not(unix))]
    {
        None
    }
}

/// Resets the process's peak resident set size to its current size. The error says why it
/// could not (not Linux, or `/proc/self/clear_refs` not writable).
///
/// With glibc, memory freed by earlier runs is first handed back to the system
/// (`malloc_trim`), so that it does not count as resident in the next run's peak.
pub(crate) fn reset_peak_rss() -> Result<(), String> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only releases free heap pages; it has no preconditions.
    unsafe {
        libc::malloc_trim(0);
    }
    #[cfg(target_os = "linux")]
    {
        std::fs::write("/proc/self/clear_refs", "5").map_err(|e| {
            format!(
                "process peak memory not measured: cannot reset it via /proc/self/clear_refs ({e})"
            )
        })
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err("process peak memory not measured: needs Linux (/proc/self/clear_refs)".to_string())
    }
}

/// The process's peak resident set size since start or the last reset, bytes.
pub(crate) fn peak_rss_bytes() -> Result<u64, String> {
    #[cfg(target_os = "linux")]
    {
        let status = std::fs::read_to_string("/proc/self/status").map_err(|e| {
            format!("process peak memory not measured: cannot read /proc/self/status ({e})")
        })?;
        parse_vm_hwm(&status).ok_or_else(|| {
            "process peak memory not measured: no VmHWM line in /proc/self/status".to_string()
        })
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err("process peak memory not measured: needs Linux (/proc/self/status)".to_string())
    }
}

/// The `VmHWM:   1234 kB` line of a `/proc/<pid>/status` text, in bytes.
#[cfg_attr(not(target_os = "linux"), allow(dead_code))]
fn parse_vm_hwm(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let mut parts = line["VmHWM:".len()..].split_whitespace();
    let kib: u64 = parts.next()?.parse().ok()?;
    match parts.next() {
        Some("kB") => kib.checked_mul(1024),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vm_hwm_line_is_read_in_bytes() {
        let status = "Name:\tx\nVmPeak:\t  999 kB\nVmHWM:\t   13560 kB\nVmRSS:\t 1 kB\n";
        assert_eq!(parse_vm_hwm(status), Some(13560 * 1024));
        assert_eq!(parse_vm_hwm("VmRSS: 1 kB\n"), None);
        assert_eq!(parse_vm_hwm("VmHWM: 12 MB\n"), None);
    }

    #[cfg(unix)]
    #[test]
    fn cpu_time_grows_with_work() {
        // Busy until the clock shows 50 ms of CPU time, or 30 s of wall time have passed
        // (a loaded machine gives the test only a share of a core; a clock that does not
        // advance fails).
        let before = process_cpu_time_s().unwrap();
        let mut x = 0u64;
        let t0 = std::time::Instant::now();
        let mut after = before;
        while after - before < 0.05 && t0.elapsed().as_secs() < 30 {
            for _ in 0..100_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
            after = process_cpu_time_s().unwrap();
        }
        assert!(after - before >= 0.05, "{before} -> {after}");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn peak_rss_after_reset_sees_a_new_allocation() {
        const BYTES: usize = 96 << 20;
        reset_peak_rss().unwrap();
        let block = vec![1u8; BYTES];
        std::hint::black_box(&block);
        let peak = peak_rss_bytes().unwrap();
        drop(block);
        // Other tests run in parallel threads of the same process and may reset the mark
        // too, so only a lower bound holds: the block is resident while we read.
        assert!(peak >= (BYTES as u64) * 9 / 10, "{peak}");
    }
}

//! Real-time pacing: absolute-deadline sleeping on CLOCK_MONOTONIC (`clock_nanosleep` with
//! TIMER_ABSTIME, so a late wake-up never shifts later deadlines), SCHED_FIFO and mlockall
//! when the process is permitted (a clear note when not), and tick timing statistics.

use std::time::Duration;

use nix::sys::time::TimeSpec;
use nix::time::{clock_gettime, clock_nanosleep, ClockId, ClockNanosleepFlags};

fn now_ns() -> u64 {
    clock_gettime(ClockId::CLOCK_MONOTONIC)
        .map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
        .unwrap_or(0)
}

/// Receive one datagram on `sock`, waiting at most `timeout`; `Ok(None)` on timeout. The wait
/// is `ppoll(2)` with a nanosecond timeout (an hrtimer), not the socket's `SO_RCVTIMEO`, which
/// the kernel rounds up to whole jiffies (4 ms at HZ = 250): a sub-millisecond wait for a
/// command became a missed 2 ms tick.
pub fn recv_within(
    sock: &std::net::UdpSocket,
    buf: &mut [u8],
    timeout: Duration,
) -> std::io::Result<Option<(usize, std::net::SocketAddr)>> {
    use std::os::fd::AsFd;
    let mut fds = [nix::poll::PollFd::new(
        sock.as_fd(),
        nix::poll::PollFlags::POLLIN,
    )];
    let ready = match nix::poll::ppoll(&mut fds, Some(TimeSpec::from_duration(timeout)), None) {
        Ok(n) => n > 0,
        Err(nix::errno::Errno::EINTR) => false,
        Err(e) => return Err(std::io::Error::from(e)),
    };
    if !ready {
        return Ok(None);
    }
    sock.set_nonblocking(true)?;
    let r = sock.recv_from(buf);
    sock.set_nonblocking(false)?;
    match r {
        Ok(x) => Ok(Some(x)),
        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(None),
        Err(e) => Err(e),
    }
}

/// Monotonic clock reading (ns).
pub fn monotonic_ns() -> u64 {
    now_ns()
}

/// Sleeps to absolute deadlines t0 + k·period.
#[derive(Debug, Clone)]
pub struct Pacer {
    t0_ns: u64,
    period_ns: u64,
    k: u64,
}

impl Pacer {
    /// Start now with `period`.
    pub fn start(period: Duration) -> Self {
        Pacer {
            t0_ns: now_ns(),
            period_ns: period.as_nanos().max(1) as u64,
            k: 0,
        }
    }

    /// The next deadline (ns).
    pub fn next_deadline_ns(&self) -> u64 {
        self.t0_ns + (self.k + 1) * self.period_ns
    }

    /// Sleep until the next deadline; returns how late the wake-up was (ns, ≥ 0) and whether
    /// the deadline had already passed before sleeping (a missed tick).
    pub fn wait(&mut self) -> (u64, bool) {
        self.k += 1;
        let deadline = self.t0_ns + self.k * self.period_ns;
        let missed = now_ns() > deadline;
        if !missed {
            let ts = TimeSpec::new(
                (deadline / 1_000_000_000) as i64,
                (deadline % 1_000_000_000) as i64,
            );
            // EINTR: wake early; the lateness below shows it and the next wait re-aims.
            let _ = clock_nanosleep(
                ClockId::CLOCK_MONOTONIC,
                ClockNanosleepFlags::TIMER_ABSTIME,
                &ts,
            );
        }
        (now_ns().saturating_sub(deadline), missed)
    }
}

/// What the process could get of real-time scheduling.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtStatus {
    /// SCHED_FIFO granted, or why not.
    pub fifo: Result<(), String>,
    /// mlockall granted, or why not.
    pub mlock: Result<(), String>,
}

impl RtStatus {
    /// One line for the operator.
    pub fn note(&self) -> String {
        let part = |name: &str, r: &Result<(), String>| match r {
            Ok(()) => format!("{name}: on"),
            Err(e) => format!("{name}: off ({e})"),
        };
        format!(
            "real-time: {}; {} (without privileges the loop runs at normal priority)",
            part("SCHED_FIFO", &self.fifo),
            part("mlockall", &self.mlock)
        )
    }
}

/// Ask for SCHED_FIFO on the current thread and lock memory, when permitted
/// (`BEAMTWIN_NO_RT=1` skips both, to measure the loop as an unprivileged user would).
pub fn try_realtime(priority: u8) -> RtStatus {
    if std::env::var_os("BEAMTWIN_NO_RT").is_some() {
        let off = Err("disabled by BEAMTWIN_NO_RT".to_string());
        return RtStatus {
            fifo: off.clone(),
            mlock: off,
        };
    }
    use thread_priority::unix::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
        ThreadSchedulePolicy,
    };
    let fifo = thread_priority::ThreadPriority::from_posix(thread_priority::ScheduleParams {
        sched_priority: priority as i32,
    });
    let fifo = set_thread_priority_and_policy(
        thread_native_id(),
        fifo,
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|e| format!("{e:?}"));
    let mlock = nix::sys::mman::mlockall(
        nix::sys::mman::MlockAllFlags::MCL_CURRENT | nix::sys::mman::MlockAllFlags::MCL_FUTURE,
    )
    .map_err(|e| e.to_string());
    RtStatus { fifo, mlock }
}

/// Put the calling thread — a helper the real-time loop started (its log writer), which
/// inherited the loop's SCHED_FIFO — one step below the loop's priority: the loop preempts it
/// whenever they meet on a CPU, and nothing at ordinary priority preempts it while it holds a
/// lock the loop needs (the allocator's: it frees what the loop allocated). At ordinary
/// priority such a writer made the loop miss ticks. Nothing when the thread is not real-time.
pub fn below_loop_priority() {
    use thread_priority::unix::{
        set_thread_priority_and_policy, thread_native_id, thread_schedule_policy_param,
        RealtimeThreadSchedulePolicy, ThreadSchedulePolicy,
    };
    let me = thread_native_id();
    let Ok((policy @ ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo), p)) =
        thread_schedule_policy_param(me)
    else {
        return;
    };
    let below = thread_priority::ScheduleParams {
        sched_priority: (p.sched_priority - 1).max(1),
    };
    let _ = set_thread_priority_and_policy(
        me,
        thread_priority::ThreadPriority::from_posix(below),
        policy,
    );
}

/// This machine's floor: `ticks` deadlines `period` apart slept to with nothing done in them
/// (cyclictest in miniature), at the calling thread's priority. A loop that misses ticks the
/// empty loop misses too is held up by the machine (a hypervisor that deschedules the virtual
/// CPU), not by its own work.
pub fn idle_loop(period: Duration, ticks: u64) -> TimingStats {
    let mut stats = TimingStats::default();
    let mut pacer = Pacer::start(period);
    for _ in 0..ticks {
        let (late_ns, missed) = pacer.wait();
        stats.record(late_ns, 0, missed);
    }
    stats
}

/// Per-tick timing and its summary.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimingStats {
    jitter_ns: Vec<u64>,
    latency_ns: Vec<u64>,
    /// Ticks whose deadline had passed (or whose sample was missing).
    pub missed: u64,
}

/// Percentiles of a timing series (µs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Maximum.
    pub max_us: f64,
}

fn percentiles(v: &[u64]) -> Percentiles {
    if v.is_empty() {
        return Percentiles {
            p50_us: 0.0,
            p99_us: 0.0,
            max_us: 0.0,
        };
    }
    let mut s = v.to_vec();
    s.sort_unstable();
    let at = |q: f64| s[((s.len() - 1) as f64 * q).round() as usize] as f64 / 1000.0;
    Percentiles {
        p50_us: at(0.5),
        p99_us: at(0.99),
        max_us: *s.last().unwrap_or(&0) as f64 / 1000.0,
    }
}

impl TimingStats {
    /// Record one tick.
    pub fn record(&mut self, jitter_ns: u64, latency_ns: u64, missed: bool) {
        self.jitter_ns.push(jitter_ns);
        self.latency_ns.push(latency_ns);
        if missed {
            self.missed += 1;
        }
    }

    /// Ticks recorded.
    pub fn ticks(&self) -> usize {
        self.jitter_ns.len()
    }

    /// Jitter percentiles.
    pub fn jitter(&self) -> Percentiles {
        percentiles(&self.jitter_ns)
    }

    /// Latency percentiles.
    pub fn latency(&self) -> Percentiles {
        percentiles(&self.latency_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pacer_keeps_absolute_deadlines_so_a_late_tick_does_not_shift_the_next() {
        let mut p = Pacer::start(Duration::from_millis(2));
        let t0 = p.t0_ns;
        p.wait();
        // Lose 5 ms: the next two deadlines are already past (missed), then it catches up on the
        // original grid rather than restarting from "now".
        std::thread::sleep(Duration::from_millis(5));
        let (_, m1) = p.wait();
        let (_, m2) = p.wait();
        assert!(m1 && m2);
        // The grid is the start's, not "now" after the loss (no bound on how late the wake-ups
        // were: that depends on the machine's load, and speed is a benchmark's business).
        assert_eq!(p.next_deadline_ns(), t0 + 4 * 2_000_000);
        p.wait();
        assert!(now_ns() >= t0 + 8_000_000, "woke before the 4th deadline");
        assert_eq!(p.next_deadline_ns(), t0 + 5 * 2_000_000);
    }

    #[test]
    fn percentiles_of_a_known_series() {
        let mut t = TimingStats::default();
        for k in 1..=100u64 {
            t.record(k * 1000, 0, k == 100);
        }
        let j = t.jitter();
        assert_eq!((j.p50_us, j.p99_us, j.max_us), (51.0, 99.0, 100.0));
        assert_eq!(t.missed, 1);
        assert_eq!(t.ticks(), 100);
    }
}

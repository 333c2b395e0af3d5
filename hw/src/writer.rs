//! The log writer thread: the one way a run records its ticks. The loop (on the caller's
//! thread) only queues each tick's [`TickMessages`]; a thread of its own writes them to the
//! MCAP [`Recorder`] (file writes, chunk compression) and hands them to the run's watcher (a
//! live view, a console), so neither ever delays a tick. When the loop runs at SCHED_FIFO the
//! writer runs one step below it ([`crate::realtime::below_loop_priority`]).

use std::collections::BTreeMap;
use std::sync::mpsc;

use crate::log::{Recorder, TickMessages};
use crate::HwError;

/// What a watcher does with each tick, on the writer thread: its messages, and the run's
/// recorder (when the run logs and its log is still writable), where it may add messages of its
/// own (an operator's action).
pub type TickHook<'a> = &'a mut (dyn FnMut(&TickMessages, Option<&mut Recorder>) + Send);

enum Entry {
    Tick(Box<TickMessages>),
    Metadata(String, BTreeMap<String, String>),
}

/// Ticks queued for a run the loop drives as fast as it goes: a writer slower than the loop
/// then holds it back instead of growing the queue without bound.
const UNPACED_QUEUE: usize = 4096;

enum Sender {
    /// A paced (real-time) loop never waits for the writer.
    Paced(mpsc::Sender<Entry>),
    /// An unpaced loop waits when the queue is full.
    Unpaced(mpsc::SyncSender<Entry>),
}

/// The loop's end of the writer thread.
pub struct LogQueue {
    tx: Sender,
}

impl LogQueue {
    fn send(&self, e: Entry) {
        // The writer ends only when this queue is dropped (or it panicked: the join says so).
        let _ = match &self.tx {
            Sender::Paced(tx) => tx.send(e).map_err(|_| ()),
            Sender::Unpaced(tx) => tx.send(e).map_err(|_| ()),
        };
    }

    /// Queue one tick's messages.
    pub fn tick(&self, m: TickMessages) {
        self.send(Entry::Tick(Box::new(m)));
    }

    /// Queue a metadata record (a rig run's link statistics at its end), written in order with
    /// the ticks.
    pub fn metadata(&self, name: &str, values: BTreeMap<String, String>) {
        self.send(Entry::Metadata(name.to_string(), values));
    }
}

/// Run `body` (the loop) on this thread while a writer thread records what it queues to `rec`
/// (when the run logs) and shows it to `hook` (when something watches); `paced` says the loop
/// keeps real-time deadlines (its queue is then unbounded, so it never waits). Returns what
/// `body` returned and the log's outcome: its first write error, else how finishing it went.
/// The log is finished on every path, a panicking `body` included.
pub fn record_aside<R>(
    rec: Option<Recorder>,
    hook: Option<TickHook<'_>>,
    paced: bool,
    body: impl FnOnce(&LogQueue) -> R,
) -> (R, Result<(), HwError>) {
    let (tx, rx) = if paced {
        let (tx, rx) = mpsc::channel();
        (Sender::Paced(tx), rx)
    } else {
        let (tx, rx) = mpsc::sync_channel(UNPACED_QUEUE);
        (Sender::Unpaced(tx), rx)
    };
    let path = rec.as_ref().map(|r| r.path().display().to_string());
    std::thread::scope(|s| {
        let writer = s.spawn(move || {
            crate::realtime::below_loop_priority();
            write(rec, rx, hook)
        });
        let queue = LogQueue { tx };
        let out = body(&queue);
        drop(queue);
        let log = writer.join().unwrap_or_else(|_| {
            Err(HwError::Log {
                path: path.unwrap_or_default(),
                message: "the log writer thread panicked".into(),
            })
        });
        (out, log)
    })
}

fn write(
    mut rec: Option<Recorder>,
    rx: mpsc::Receiver<Entry>,
    mut hook: Option<TickHook<'_>>,
) -> Result<(), HwError> {
    let mut first_err = None;
    for e in rx {
        let r = match e {
            Entry::Tick(t) => {
                let written = rec.as_mut().map_or(Ok(()), |r| r.tick(&t));
                if let Some(h) = hook.as_mut() {
                    h(&t, rec.as_mut());
                }
                written
            }
            Entry::Metadata(name, md) => rec.as_mut().map_or(Ok(()), |r| r.metadata(&name, md)),
        };
        if let Err(e) = r {
            // The first error is the one reported; the log stops there (the run goes on, and
            // the watcher still sees every tick).
            first_err.get_or_insert(e);
            rec = None;
        }
    }
    let fin = rec.map_or(Ok(()), Recorder::finish);
    match first_err {
        Some(e) => Err(e),
        None => fin,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::{read_log, RunMeta};

    fn meta() -> RunMeta {
        RunMeta {
            beamtwin_version: "test".into(),
            backend: "test".into(),
            law: "open-loop".into(),
            excitation: "none".into(),
            sample_period_s: 0.002,
            seed: 0,
            rig_toml: String::new(),
            controller_toml: String::new(),
        }
    }

    fn tick(k: u64) -> TickMessages {
        let tick = crate::Tick {
            sample: controller::Sample {
                time_s: k as f64 * 0.002,
                ..Default::default()
            },
            command: controller::Command::default(),
            timing: crate::TickTiming::default(),
        };
        TickMessages::new(
            &tick,
            &crate::Probes::default(),
            "open-loop",
            &controller::Internals::default(),
            false,
            None,
        )
    }

    #[test]
    fn every_queued_tick_is_written_in_order_and_watched_on_the_writer_thread() {
        let dir = std::env::temp_dir().join(format!("hw-writer-{}", std::process::id()));
        let path = dir.join("run.mcap");
        let loop_thread = std::thread::current().id();
        let mut other_thread = true;
        for paced in [true, false] {
            let mut seen = Vec::new();
            let mut hook = |m: &TickMessages, rec: Option<&mut Recorder>| {
                seen.push(m.sample.t_s);
                other_thread &= std::thread::current().id() != loop_thread;
                assert!(
                    rec.is_some(),
                    "a logging run hands the watcher its recorder"
                );
            };
            let rec = Recorder::create(&path, &meta()).unwrap();
            let (n, log) = record_aside(Some(rec), Some(&mut hook), paced, |q| {
                // More than the unpaced queue holds: the loop waits, nothing is dropped.
                for k in 0..(UNPACED_QUEUE as u64 + 500) {
                    q.tick(tick(k));
                }
                q.metadata("end", BTreeMap::from([("k".to_string(), "v".to_string())]));
                7
            });
            assert_eq!(n, 7);
            log.unwrap();
            let log = read_log(&path).unwrap();
            assert_eq!(log.samples.len(), UNPACED_QUEUE + 500, "paced = {paced}");
            assert!(log.samples.windows(2).all(|w| w[1].t_s > w[0].t_s));
            assert_eq!(seen.len(), UNPACED_QUEUE + 500);
            assert!(log.metadata.contains_key("end"), "paced = {paced}");
        }
        assert!(other_thread, "the watcher ran on the loop's thread");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_panicking_loop_still_leaves_a_finished_log() {
        let dir = std::env::temp_dir().join(format!("hw-writer-panic-{}", std::process::id()));
        let path = dir.join("run.mcap");
        let rec = Recorder::create(&path, &meta()).unwrap();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            record_aside(Some(rec), None, true, |q| {
                for k in 0..100 {
                    q.tick(tick(k));
                }
                panic!("the loop failed");
            })
        }));
        assert!(r.is_err());
        let log = read_log(&path).unwrap();
        assert_eq!(log.samples.len(), 100);
        std::fs::remove_dir_all(&dir).ok();
    }
}

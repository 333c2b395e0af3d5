//! The log writer thread: the one way a run records its ticks. The loop only queues each
//! tick's [`TickMessages`] (and any message of its own, already serialised); a thread of its
//! own writes them to the MCAP [`Recorder`] (file writes, chunk compression) and hands each tick,
//! and each message of the run's own, to the run's watcher (a live view, a console), so neither
//! ever delays a tick. When the loop
//! runs at SCHED_FIFO the writer runs one step below it
//! ([`crate::realtime::below_loop_priority`]).

use std::collections::BTreeMap;
use std::sync::mpsc;

use crate::log::{Encoded, Message, Recorder, TickMessages};
use crate::HwError;

/// A run's watcher (a live view, a console), on the writer thread: it sees what the log gets, in
/// the log's order.
pub trait Watch: Send {
    /// Each tick: its messages, and the run's recorder (when the run logs and its log is still
    /// writable), where the watcher may add messages of its own (an operator's action).
    fn tick(&mut self, m: &TickMessages, rec: Option<&mut Recorder>);

    /// Each message the run queued of its own ([`LogWriter::message`]: a training session's
    /// events, actions and score), as the log gets it; none by default.
    fn message(&mut self, _m: &Encoded) {}
}

/// A run's watcher, as the writer holds it.
pub type TickHook = Box<dyn Watch>;

/// A watcher of the ticks only, from a closure (the run's own messages pass it by).
pub fn on_tick(f: impl FnMut(&TickMessages, Option<&mut Recorder>) + Send + 'static) -> TickHook {
    struct Ticks<F>(F);
    impl<F: FnMut(&TickMessages, Option<&mut Recorder>) + Send> Watch for Ticks<F> {
        fn tick(&mut self, m: &TickMessages, rec: Option<&mut Recorder>) {
            (self.0)(m, rec)
        }
    }
    Box::new(Ticks(f))
}

/// What derives messages from each tick on the writer thread before it is written and watched
/// (shadow mode's estimator): it sees every tick in order and adds to
/// [`TickMessages::extra`]; it runs off the loop, so it never delays a tick.
pub type TickStage = Box<dyn FnMut(&mut TickMessages) + Send>;

enum Entry {
    Tick(Box<TickMessages>),
    Message(Encoded),
    Metadata(String, BTreeMap<String, String>),
    Watch(TickHook),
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

/// A run's log writer thread, started with [`LogWriter::start`] and ended with
/// [`LogWriter::finish`] (or when dropped: the log is finished on every path, a panicking loop
/// included).
pub struct LogWriter {
    tx: Option<Sender>,
    thread: Option<std::thread::JoinHandle<Result<(), HwError>>>,
    path: String,
}

impl LogWriter {
    /// Start the thread: it records to `rec` (when the run logs) and shows each tick to `hook`
    /// (when something watches); `paced` says the loop keeps real-time deadlines (its queue is
    /// then unbounded, so it never waits).
    pub fn start(rec: Option<Recorder>, hook: Option<TickHook>, paced: bool) -> Self {
        Self::start_staged(rec, None, hook, paced)
    }

    /// [`LogWriter::start`] with a `stage` that sees each tick first, on the writer thread, and
    /// adds its own messages to it (written to the log and shown to `hook` with the tick's).
    pub fn start_staged(
        rec: Option<Recorder>,
        stage: Option<TickStage>,
        hook: Option<TickHook>,
        paced: bool,
    ) -> Self {
        let (tx, rx) = if paced {
            let (tx, rx) = mpsc::channel();
            (Sender::Paced(tx), rx)
        } else {
            let (tx, rx) = mpsc::sync_channel(UNPACED_QUEUE);
            (Sender::Unpaced(tx), rx)
        };
        let path = rec
            .as_ref()
            .map(|r| r.path().display().to_string())
            .unwrap_or_default();
        let thread = std::thread::Builder::new()
            .name("log writer".into())
            .spawn(move || {
                crate::realtime::below_loop_priority();
                write(rec, rx, stage, hook)
            });
        LogWriter {
            tx: Some(tx),
            // Without a thread (none could be made) every entry is refused, and finish says so.
            thread: thread.ok(),
            path,
        }
    }

    fn send(&self, e: Entry) {
        // The writer ends only when this handle finishes (or it panicked: finish says so).
        let _ = match &self.tx {
            Some(Sender::Paced(tx)) => tx.send(e).map_err(|_| ()),
            Some(Sender::Unpaced(tx)) => tx.send(e).map_err(|_| ()),
            None => Err(()),
        };
    }

    /// Queue one tick's messages.
    pub fn tick(&self, m: TickMessages) {
        self.send(Entry::Tick(Box::new(m)));
    }

    /// Queue a message of the run's own (a training session's event, say), serialised here.
    pub fn message<M: Message>(&self, m: &M) -> Result<(), HwError> {
        let e = Encoded::of(m).map_err(|e| HwError::Log {
            path: self.path.clone(),
            message: e.to_string(),
        })?;
        self.send(Entry::Message(e));
        Ok(())
    }

    /// Queue a metadata record (a rig run's link statistics at its end), written in order with
    /// the ticks.
    pub fn metadata(&self, name: &str, values: BTreeMap<String, String>) {
        self.send(Entry::Metadata(name.to_string(), values));
    }

    /// Show every tick and message queued from now on to `hook` too (a watcher that came after
    /// the start).
    pub fn watch(&self, hook: TickHook) {
        self.send(Entry::Watch(hook));
    }

    /// Write what is queued, finish the log and end the thread: the log's first write error,
    /// else how finishing it went.
    pub fn finish(mut self) -> Result<(), HwError> {
        self.end()
    }

    fn end(&mut self) -> Result<(), HwError> {
        drop(self.tx.take());
        let Some(t) = self.thread.take() else {
            return match self.path.is_empty() {
                true => Ok(()),
                false => Err(self.panicked("could not be started")),
            };
        };
        t.join().unwrap_or_else(|_| Err(self.panicked("panicked")))
    }

    fn panicked(&self, what: &str) -> HwError {
        HwError::Log {
            path: self.path.clone(),
            message: format!("the log writer thread {what}"),
        }
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        let _ = self.end();
    }
}

fn write(
    mut rec: Option<Recorder>,
    rx: mpsc::Receiver<Entry>,
    mut stage: Option<TickStage>,
    mut hook: Option<TickHook>,
) -> Result<(), HwError> {
    let mut first_err = None;
    for e in rx {
        let r = match e {
            Entry::Tick(mut t) => {
                if let Some(s) = stage.as_mut() {
                    s(&mut t);
                }
                let written = rec.as_mut().map_or(Ok(()), |r| r.tick(&t));
                if let Some(h) = hook.as_mut() {
                    h.tick(&t, rec.as_mut());
                }
                written
            }
            Entry::Message(m) => {
                let written = rec.as_mut().map_or(Ok(()), |r| r.encoded(&m));
                if let Some(h) = hook.as_mut() {
                    h.message(&m);
                }
                written
            }
            Entry::Metadata(name, md) => rec.as_mut().map_or(Ok(()), |r| r.metadata(&name, md)),
            Entry::Watch(h) => {
                hook = Some(h);
                Ok(())
            }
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

    #[derive(Debug, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
    struct Note {
        t_s: f64,
        text: String,
    }
    impl Message for Note {
        const TOPIC: &'static str = "/test/note";
        const SCHEMA: &'static str = "test.Note";
        fn t_s(&self) -> f64 {
            self.t_s
        }
    }

    #[test]
    fn every_queued_tick_is_written_in_order_and_watched_on_the_writer_thread() {
        let dir = std::env::temp_dir().join(format!("hw-writer-{}", std::process::id()));
        let path = dir.join("run.mcap");
        let loop_thread = std::thread::current().id();
        for paced in [true, false] {
            let seen = std::sync::Arc::new(std::sync::Mutex::new((0usize, true)));
            let s = seen.clone();
            let hook = on_tick(move |_, rec| {
                let mut s = s.lock().unwrap();
                s.0 += 1;
                s.1 &= std::thread::current().id() != loop_thread;
                assert!(
                    rec.is_some(),
                    "a logging run hands the watcher its recorder"
                );
            });
            let rec = Recorder::create(&path, &meta()).unwrap();
            let w = LogWriter::start(Some(rec), Some(hook), paced);
            // More than the unpaced queue holds: the loop waits, nothing is dropped.
            let n = UNPACED_QUEUE as u64 + 500;
            for k in 0..n {
                w.tick(tick(k));
            }
            let note = Note {
                t_s: 1.0,
                text: "typed elsewhere".into(),
            };
            w.message(&note).unwrap();
            w.metadata("end", BTreeMap::from([("k".to_string(), "v".to_string())]));
            w.finish().unwrap();
            let log = read_log(&path).unwrap();
            assert_eq!(log.samples.len(), n as usize, "paced = {paced}");
            assert!(log.samples.windows(2).all(|w| w[1].t_s > w[0].t_s));
            assert!(log.metadata.contains_key("end"), "paced = {paced}");
            let notes: Vec<Note> = log.messages().unwrap();
            assert_eq!(notes.len(), 1);
            assert_eq!(notes[0].text, "typed elsewhere");
            let s = seen.lock().unwrap();
            assert_eq!(s.0, n as usize);
            assert!(s.1, "the watcher ran on the loop's thread");
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_watcher_added_later_sees_the_ticks_queued_after_it() {
        let seen = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let w = LogWriter::start(None, None, true);
        for k in 0..10 {
            w.tick(tick(k));
        }
        let s = seen.clone();
        w.watch(on_tick(move |_, rec| {
            assert!(rec.is_none(), "no log, no recorder");
            s.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        }));
        for k in 10..25 {
            w.tick(tick(k));
        }
        w.finish().unwrap();
        assert_eq!(seen.load(std::sync::atomic::Ordering::SeqCst), 15);
    }

    /// #26: a watcher sees the run's own messages as the log gets them, in order with the ticks.
    #[test]
    fn a_watcher_sees_the_runs_own_messages_in_order_with_the_ticks() {
        type Seen = std::sync::Arc<std::sync::Mutex<Vec<String>>>;
        struct Both(Seen);
        impl Watch for Both {
            fn tick(&mut self, m: &TickMessages, _: Option<&mut Recorder>) {
                self.0
                    .lock()
                    .unwrap()
                    .push(format!("tick {}", m.sample.t_s));
            }
            fn message(&mut self, m: &Encoded) {
                let note: Note = serde_json::from_slice(m.data()).unwrap();
                assert_eq!((m.topic(), m.t_s()), (Note::TOPIC, note.t_s));
                self.0.lock().unwrap().push(note.text);
            }
        }
        let seen = Seen::default();
        let w = LogWriter::start(None, Some(Box::new(Both(seen.clone()))), true);
        w.tick(tick(0));
        let note = Note {
            t_s: 0.002,
            text: "between".into(),
        };
        w.message(&note).unwrap();
        w.tick(tick(1));
        w.finish().unwrap();
        assert_eq!(*seen.lock().unwrap(), ["tick 0", "between", "tick 0.002"]);
    }

    #[test]
    fn a_panicking_loop_still_leaves_a_finished_log() {
        let dir = std::env::temp_dir().join(format!("hw-writer-panic-{}", std::process::id()));
        let path = dir.join("run.mcap");
        let rec = Recorder::create(&path, &meta()).unwrap();
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            let w = LogWriter::start(Some(rec), None, true);
            for k in 0..100 {
                w.tick(tick(k));
            }
            panic!("the loop failed");
        }));
        assert!(r.is_err());
        let log = read_log(&path).unwrap();
        assert_eq!(log.samples.len(), 100);
        std::fs::remove_dir_all(&dir).ok();
    }
}

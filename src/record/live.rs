//! Live consumers of a flight's records: the hook that lets a Foxglove WebSocket server or a
//! Zenoh publisher see every message the MCAP file gets, as it is written.
//!
//! A [`LiveSink`] is handed to a running [`super::Recorder`] with
//! [`super::Recorder::add_live`]. The writer thread calls [`LiveSink::publish`] for every
//! record it encodes, in queue order, with the same topic, schema and JSON bytes the file
//! gets (also after a file write error: a live view may outlast a full disk). The call is on
//! the writer thread, so an implementation must never block: it hands the bytes to its own
//! task (a bounded channel, dropping when full) and returns. [`LiveSink::finish`] is called
//! once when the recording ends.
//!
//! Units: `log_time_ns` is run-clock ns, as in the file (see [`crate::time::RunClock`]).

use super::message::Kind;
use crate::time::Nanos;

/// One encoded record, as written to the MCAP file.
#[derive(Clone, Copy, Debug)]
pub struct LiveMessage<'a> {
    /// The channel's topic, e.g. `/cf1/state`.
    pub topic: &'a str,
    /// Its kind: [`Kind::schema_name`] and [`Kind::schema_json`] give the schema.
    pub kind: Kind,
    /// Log time, run-clock ns.
    pub log_time_ns: Nanos,
    /// The JSON message (UTF-8), byte for byte what the file holds.
    pub json: &'a [u8],
}

/// A live consumer of the records. See the module docs: never block in [`Self::publish`].
pub trait LiveSink: Send {
    /// A short name for errors and the event log (e.g. `foxglove ws://127.0.0.1:8765`).
    fn name(&self) -> String;
    /// One record, on the writer thread.
    fn publish(&mut self, message: &LiveMessage<'_>);
    /// The recording has ended (called once, after the last [`Self::publish`]).
    fn finish(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::types::ConsoleLine;
    use crate::record::{Record, RecordConfig, Recorder, RunInfo};
    use std::sync::{Arc, Mutex};

    #[derive(Default)]
    struct Seen {
        topics: Vec<(String, Kind, Nanos, Vec<u8>)>,
        finished: usize,
    }

    struct Tap(Arc<Mutex<Seen>>);

    impl LiveSink for Tap {
        fn name(&self) -> String {
            "tap".into()
        }
        fn publish(&mut self, m: &LiveMessage<'_>) {
            let mut s = self.0.lock().unwrap();
            s.topics
                .push((m.topic.to_string(), m.kind, m.log_time_ns, m.json.to_vec()));
        }
        fn finish(&mut self) {
            self.0.lock().unwrap().finished += 1;
        }
    }

    #[test]
    fn a_live_sink_sees_every_record_the_file_gets_and_the_end() {
        let dir = std::env::temp_dir().join(format!("cfswarm-live-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let run = RunInfo::new("live", 0);
        let rec =
            Recorder::create_at(&dir.join("live.mcap"), &run, &RecordConfig::default()).unwrap();
        let seen = Arc::new(Mutex::new(Seen::default()));
        rec.add_live(Box::new(Tap(seen.clone())));
        let line = |t: &str| Record::Console {
            drone: "cf1".into(),
            msg: ConsoleLine {
                text: t.into(),
                ..Default::default()
            },
        };
        assert!(rec.log(1_000, line("one")));
        assert!(rec.log(2_000, line("two")));
        let path = rec.path().to_path_buf();
        rec.finish().unwrap();

        let s = seen.lock().unwrap();
        assert_eq!(s.finished, 1, "finish is called once");
        assert_eq!(s.topics.len(), 2);
        assert_eq!(s.topics[0].0, "/cf1/console");
        assert_eq!(s.topics[0].1, Kind::Console);
        assert_eq!(s.topics[1].2, 2_000);
        // Byte for byte what the file holds.
        let bytes = std::fs::read(&path).unwrap();
        let file = mcap::MessageStream::new(&bytes).unwrap();
        let in_file: Vec<Vec<u8>> = file
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic == "/cf1/console")
            .map(|m| m.data.to_vec())
            .collect();
        assert_eq!(in_file, vec![s.topics[0].3.clone(), s.topics[1].3.clone()]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

//! A `ConnectionTrait` wrapper that resends lost requests: crazyflie-lib sends each request of
//! its connect sequence once (protocol version, log reset, TOC info and items, memory info,
//! parameter reads) and waits for the reply forever, so over a link that loses packets
//! (UDP: a lost datagram is lost) one lost reply would hang the drone. Here every idempotent
//! request is remembered until a reply with its prefix comes back (`wait_packet`'s match:
//! port, channel, leading bytes) and sent again after [`RESEND_AFTER`]; the extra replies a
//! resend can cause are dropped, so the lib sees one reply per request (its TOC fetch takes
//! *any* item reply as the one it asked for). A lost reply costs time, not the drone.
//!
//! Which requests (CRTP ports and channels as in the firmware's `crtp.h`, crazyflie-lib's
//! subsystems): platform version queries (13/1); parameter TOC (2/0), read (2/1) and write
//! (2/2: writing a value twice leaves it written); memory (4/0–2); log TOC (5/0) and the log control commands
//! reset, start, stop, create, append and delete (5/1). A create or delete that was resent can
//! find its first copy done: the firmware then answers `EEXIST` (17) / `ENOENT` (2) (`log.c`),
//! which is the success the lost first reply carried, and is passed on as success. An append
//! (v2, what crazyflie-lib sends) is not resent as it was: if only its reply was lost, the
//! copy would append its variables a second time and a later append to the block would no
//! longer fit (`E2BIG`, seen in the UDP soak). It is resent as delete + create of the whole
//! block with every variable the client asked it to hold (tracked from the create and append
//! requests), which leaves the same block whether or not the first copy arrived; the create's
//! reply answers the append (an `EEXIST` there means the delete was lost: rebuilt again). A
//! CRTP packet carries at most 30 bytes ([`VARS_PER_PACKET`] variables after the command and
//! block id), so a block of more variables (the console's state block has 10) is rebuilt as
//! delete + create of the first nine + appends of the rest, and the last append's reply
//! answers, once the create's reply said the block was made (a create carrying all ten was
//! 32 bytes, never answered, and hung the connect for good: the UDP soak's hang).
//! A v1 append resent after its reply was lost appends twice; if the copy no longer fits,
//! its `E2BIG` (7) is passed on as the first copy's success. Memory info, reads and writes
//! (port 4) are resent too (trajectory uploads, the lib's memory scan at connect). Setpoints,
//! console and log data are streams and pass untouched; so does everything on a link that
//! loses nothing (the radio's own ARQ already hides its losses: a resend there only happens
//! when a reply is later than [`RESEND_AFTER`], and its duplicate is dropped).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use async_trait::async_trait;
use crazyflie_lib::crazyflie_link::{
    self, Connection, ConnectionStatus, ConnectionTrait, Packet, RadioLinkStatistics,
};
use tokio::time::Instant;

/// A request without a reply for this long is sent again.
pub const RESEND_AFTER: Duration = Duration::from_millis(200);
/// A request is given up after this many resends (the connect timeout usually ends it first).
const MAX_RESENDS: u32 = 50;
/// Extra replies still expected after a resend are forgotten after this long.
const EXTRA_TTL: Duration = Duration::from_secs(5);

const LOG_CONTROL_DELETE: u8 = 2;
const LOG_CONTROL_APPEND: u8 = 1;
const LOG_CONTROL_APPEND_V2: u8 = 7;
const ERRNO_E2BIG: u8 = 7;
const LOG_CONTROL_CREATE_V2: u8 = 6;
const LOG_CONTROL_CREATE: u8 = 0;
const ERRNO_ENOENT: u8 = 2;
const ERRNO_EEXIST: u8 = 17;
const LOG_CONTROL_RESET: u8 = 5;
/// Log variables one create or append (v2) can carry: `[cmd, block, (type, id u16)…]` in a
/// CRTP packet's 30-byte payload (`CRTP_MAX_DATA_SIZE`, firmware `crtp.h`).
pub const VARS_PER_PACKET: usize = 9;

/// How much of a request's data its reply starts with, if the request may be resent.
fn reply_prefix(pk: &Packet) -> Option<usize> {
    let data = pk.get_data();
    let n = data.len();
    match (pk.get_port(), pk.get_channel()) {
        // Platform: version / info queries on channel 1 echo the command byte.
        (13, 1) if n >= 1 => Some(1),
        // Parameters: TOC commands echo [cmd, index…]; reads and writes echo the id.
        (2, 0) if n >= 1 => Some(n.min(3)),
        (2, 1) | (2, 2) if n >= 2 => Some(2),
        // Memory (`mem.c`): info commands echo [cmd] / [cmd, id]; reads and writes echo
        // [id, address (4 bytes)] (reading twice reads the same; writing twice writes the same).
        (4, 0) if n >= 1 => Some(n.min(2)),
        (4, 1) | (4, 2) if n >= 5 => Some(5),
        // Log: TOC as parameters; control commands echo [cmd, block id] (reset: [cmd]).
        (5, 0) if n >= 1 => Some(n.min(3)),
        (5, 1) if n >= 1 => match data[0] {
            5 => Some(1),
            LOG_CONTROL_CREATE
            | LOG_CONTROL_CREATE_V2
            | LOG_CONTROL_APPEND
            | LOG_CONTROL_APPEND_V2
            | LOG_CONTROL_DELETE
            | 3
            | 4 if n >= 2 => Some(2),
            _ => None,
        },
        _ => None,
    }
}

#[derive(Debug)]
struct Pending {
    packet: Packet,
    prefix: usize,
    sent_at: Instant,
    resends: u32,
    /// An append resent as delete + create of its whole block ([`rebuild_packets`]): the
    /// create's reply answers it too.
    rebuilt: bool,
    /// The rebuild's appends after its create (a block of more than [`VARS_PER_PACKET`]
    /// variables); 0: the create's reply answers.
    rebuild_tail: u32,
    /// The current rebuild round as its replies come back: the create's outcome, and the
    /// tail appends answered so far with the first error among them.
    round_create_ok: Option<bool>,
    round_tail_seen: u32,
    round_tail_err: u8,
}

impl Pending {
    fn new(packet: Packet, prefix: usize, sent_at: Instant) -> Self {
        Self {
            packet,
            prefix,
            sent_at,
            resends: 0,
            rebuilt: false,
            rebuild_tail: 0,
            round_create_ok: None,
            round_tail_seen: 0,
            round_tail_err: 0,
        }
    }

    fn answered_by(&self, pk: &Packet) -> bool {
        (self.packet.get_port() == pk.get_port()
            && self.packet.get_channel() == pk.get_channel()
            && pk
                .get_data()
                .starts_with(&self.packet.get_data()[..self.prefix]))
            || (self.rebuilt && is_create_reply(pk, self.packet.get_data()[1]))
    }
}

/// Whether `pk` answers a log block create (v2) of `block`.
fn is_create_reply(pk: &Packet, block: u8) -> bool {
    pk.get_port() == 5
        && pk.get_channel() == 1
        && pk.get_data().len() >= 3
        && pk.get_data()[..2] == [LOG_CONTROL_CREATE_V2, block]
}

/// Whether `pk` is a log block append (v2) request, `[7, block, (type, id u16)…]`.
fn is_append_v2(pk: &Packet) -> bool {
    pk.get_port() == 5
        && pk.get_channel() == 1
        && pk.get_data().len() >= 2
        && pk.get_data()[0] == LOG_CONTROL_APPEND_V2
}

/// The variables the client has asked each log block to hold (`[type, id lo, id hi]` each,
/// from its create and append requests, `log.c`'s v2 commands): what a rebuilt block holds.
fn track_blocks(blocks: &mut std::collections::BTreeMap<u8, Vec<u8>>, pk: &Packet) {
    if pk.get_port() != 5 || pk.get_channel() != 1 {
        return;
    }
    match pk.get_data().as_slice() {
        [LOG_CONTROL_RESET, ..] => blocks.clear(),
        [LOG_CONTROL_CREATE_V2, block, vars @ ..] => {
            blocks.insert(*block, vars.to_vec());
        }
        [LOG_CONTROL_APPEND_V2, block, vars @ ..] => {
            blocks.entry(*block).or_default().extend_from_slice(vars);
        }
        [LOG_CONTROL_DELETE, block, ..] => {
            blocks.remove(block);
        }
        _ => {}
    }
}

/// An append resent as it was would append its variables a second time when only its reply
/// was lost, and a later append to the block would then no longer fit (E2BIG). Resent, it
/// becomes delete + create of the block with every variable asked for so far: the same
/// block whether or not the first copy arrived (a delete of a missing block answers ENOENT,
/// harmless). The create carries the first [`VARS_PER_PACKET`] variables, appends the rest,
/// so that every packet fits CRTP's 30 bytes. `None` when the block is unknown (then it is
/// resent as it was).
fn rebuild_packets(
    blocks: &std::collections::BTreeMap<u8, Vec<u8>>,
    append: &Packet,
) -> Option<Vec<Packet>> {
    let block = append.get_data()[1];
    let vars = blocks.get(&block)?;
    let mut chunks = vars.chunks(3 * VARS_PER_PACKET);
    let mut create = vec![LOG_CONTROL_CREATE_V2, block];
    create.extend_from_slice(chunks.next().unwrap_or(&[]));
    let mut out = vec![
        Packet::new(5, 1, vec![LOG_CONTROL_DELETE, block]),
        Packet::new(5, 1, create),
    ];
    for c in chunks {
        let mut d = vec![LOG_CONTROL_APPEND_V2, block];
        d.extend_from_slice(c);
        out.push(Packet::new(5, 1, d));
    }
    Some(out)
}

#[derive(Debug, Default)]
struct State {
    pending: VecDeque<Pending>,
    /// Replies a resend may still cause: (request, how many, forget after).
    extra: Vec<(Pending, u32, Instant)>,
    /// Each log block's variables as the client asked for them ([`track_blocks`]).
    blocks: std::collections::BTreeMap<u8, Vec<u8>>,
    resent_total: u64,
    duplicates_dropped: u64,
}

/// Counters of the wrapper (monotonic), for tests and the console.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RetryCounters {
    pub resent: u64,
    pub duplicates_dropped: u64,
}

/// The wrapper. [`RetryConnection::new`] starts its resend timer on the current runtime.
pub struct RetryConnection {
    inner: Arc<Connection>,
    state: Arc<Mutex<State>>,
    timer: tokio::task::JoinHandle<()>,
}

impl RetryConnection {
    pub fn new(inner: Connection) -> Self {
        let inner = Arc::new(inner);
        let state = Arc::new(Mutex::new(State::default()));
        let timer = tokio::spawn(resend_loop(Arc::downgrade(&inner), state.clone()));
        Self {
            inner,
            state,
            timer,
        }
    }

    /// A handle on the counters that outlives the boxed connection.
    pub fn counters_handle(&self) -> RetryProbe {
        RetryProbe(self.state.clone())
    }
}

/// Reads a [`RetryConnection`]'s counters.
#[derive(Clone)]
pub struct RetryProbe(Arc<Mutex<State>>);

impl RetryProbe {
    pub fn counters(&self) -> RetryCounters {
        let s = self.0.lock().unwrap_or_else(|e| e.into_inner());
        RetryCounters {
            resent: s.resent_total,
            duplicates_dropped: s.duplicates_dropped,
        }
    }
}

impl Drop for RetryConnection {
    fn drop(&mut self) {
        self.timer.abort();
    }
}

async fn resend_loop(inner: std::sync::Weak<Connection>, state: Arc<Mutex<State>>) {
    loop {
        tokio::time::sleep(RESEND_AFTER / 4).await;
        let Some(conn) = inner.upgrade() else {
            return;
        };
        let now = Instant::now();
        let due: Vec<Packet> = {
            let mut s = state.lock().unwrap_or_else(|e| e.into_inner());
            s.pending.retain(|p| p.resends < MAX_RESENDS);
            s.extra.retain(|(_, n, until)| *n > 0 && *until > now);
            let mut due = Vec::new();
            let mut rebuilds = Vec::new();
            let State {
                pending, blocks, ..
            } = &mut *s;
            for p in pending.iter_mut() {
                if now.duration_since(p.sent_at) >= RESEND_AFTER {
                    p.sent_at = now;
                    p.resends += 1;
                    match is_append_v2(&p.packet)
                        .then(|| rebuild_packets(blocks, &p.packet))
                        .flatten()
                    {
                        Some(packets) => {
                            p.rebuilt = true;
                            p.rebuild_tail = packets.len().saturating_sub(2) as u32;
                            p.round_create_ok = None;
                            p.round_tail_seen = 0;
                            p.round_tail_err = 0;
                            rebuilds.push(p.packet.get_data()[1]);
                            due.extend(packets);
                        }
                        None => due.push(p.packet.clone()),
                    }
                }
            }
            // The delete's reply of each rebuild is not the client's: drop it.
            for block in rebuilds {
                let delete = Packet::new(5, 1, vec![LOG_CONTROL_DELETE, block]);
                s.extra
                    .push((Pending::new(delete, 2, now), 1, now + EXTRA_TTL));
            }
            s.resent_total += due.len() as u64;
            due
        };
        for pk in due {
            if conn.send_packet(pk).await.is_err() {
                return;
            }
        }
    }
}

/// What to do with a packet from the drone.
fn on_downlink(s: &mut State, mut pk: Packet, now: Instant) -> Option<Packet> {
    if let Some(i) = s.pending.iter().position(|p| p.answered_by(&pk)) {
        let block = s.pending[i].packet.get_data().get(1).copied().unwrap_or(0);
        if s.pending[i].rebuilt && s.pending[i].rebuild_tail > 0 {
            // A rebuild in several packets: its create's reply opens the round (dropped: the
            // client asked for an append), the tail appends' replies follow in order; the
            // last of them answers if the create made the block. A failed round (EEXIST: the
            // delete was lost), or an append's reply outside a round (the first copy's, late),
            // waits for the next rebuild.
            let p = &mut s.pending[i];
            let data = pk.get_data();
            let err = data.get(2).copied().unwrap_or(0);
            s.duplicates_dropped += 1;
            if is_create_reply(&pk, block) {
                p.round_create_ok = Some(err == 0);
                p.round_tail_seen = 0;
                p.round_tail_err = 0;
                return None;
            }
            if p.round_create_ok != Some(true) {
                return None;
            }
            p.round_tail_seen += 1;
            if p.round_tail_err == 0 {
                p.round_tail_err = err;
            }
            if p.round_tail_seen < p.rebuild_tail {
                return None;
            }
            s.duplicates_dropped -= 1;
            let p = s.pending.remove(i).expect("index from position");
            let answer = Packet::new(5, 1, vec![LOG_CONTROL_APPEND_V2, block, p.round_tail_err]);
            // Every reply of the other rounds (and the first copy's) is still to be dropped.
            let n = p.resends * (1 + p.rebuild_tail) + 1;
            s.extra.push((p, n, now + EXTRA_TTL));
            return Some(answer);
        }
        if s.pending[i].rebuilt && is_create_reply(&pk, block) {
            // The rebuild's create: success answers the append; EEXIST means its delete was
            // lost (the block is as it was): the next resend rebuilds again.
            let err = pk.get_data()[2];
            if err == ERRNO_EEXIST {
                s.duplicates_dropped += 1;
                return None;
            }
            let p = s.pending.remove(i).expect("index from position");
            let mut d = vec![LOG_CONTROL_APPEND_V2, p.packet.get_data()[1], err];
            d.extend_from_slice(&pk.get_data()[3..]);
            let n = p.resends;
            s.extra.push((p, n, now + EXTRA_TTL));
            return Some(Packet::new(5, 1, d));
        }
        let p = s.pending.remove(i).expect("index from position");
        if p.resends > 0 {
            pk = as_first_reply(&p, pk);
            let n = p.resends;
            s.extra.push((p, n, now + EXTRA_TTL));
        }
        return Some(pk);
    }
    if let Some(e) = s
        .extra
        .iter_mut()
        .find(|(p, n, _)| *n > 0 && p.answered_by(&pk))
    {
        e.1 -= 1;
        s.duplicates_dropped += 1;
        return None;
    }
    Some(pk)
}

/// A resent log create/delete whose first copy was done answers EEXIST/ENOENT: that is the
/// success the lost first reply carried.
fn as_first_reply(req: &Pending, pk: Packet) -> Packet {
    let (rq, data) = (req.packet.get_data(), pk.get_data());
    // A rebuilt append never reached the firmware twice: its own answer stands.
    if req.rebuilt || req.packet.get_port() != 5 || req.packet.get_channel() != 1 || data.len() < 3
    {
        return pk;
    }
    let done_already = matches!(
        (rq[0], data[2]),
        (LOG_CONTROL_CREATE | LOG_CONTROL_CREATE_V2, ERRNO_EEXIST)
            | (LOG_CONTROL_DELETE, ERRNO_ENOENT)
            | (LOG_CONTROL_APPEND | LOG_CONTROL_APPEND_V2, ERRNO_E2BIG)
    );
    if !done_already {
        return pk;
    }
    let mut d = data.to_vec();
    d[2] = 0;
    Packet::new(pk.get_port(), pk.get_channel(), d)
}

#[async_trait]
impl ConnectionTrait for RetryConnection {
    async fn wait_close(&self) -> String {
        self.inner.wait_close().await
    }
    async fn close(&self) {
        self.timer.abort();
        self.inner.close().await
    }
    async fn status(&self) -> ConnectionStatus {
        self.inner.status().await
    }
    async fn wait_disconnect(&self) {
        self.inner.wait_disconnect().await
    }
    async fn send_packet(&self, packet: Packet) -> crazyflie_link::error::Result<()> {
        if let Some(prefix) = reply_prefix(&packet) {
            let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
            // A request the lib repeats itself replaces the one already waiting.
            track_blocks(&mut s.blocks, &packet);
            let req = Pending::new(packet.clone(), prefix, Instant::now());
            s.pending.retain(|p| {
                !(p.packet.get_port() == req.packet.get_port()
                    && p.packet.get_channel() == req.packet.get_channel()
                    && p.packet.get_data()[..p.prefix] == req.packet.get_data()[..req.prefix])
            });
            s.pending.push_back(req);
        }
        self.inner.send_packet(packet).await
    }
    async fn recv_packet(&self) -> crazyflie_link::error::Result<Packet> {
        loop {
            let pk = self.inner.recv_packet().await?;
            let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(pk) = on_downlink(&mut s, pk, Instant::now()) {
                return Ok(pk);
            }
        }
    }
    async fn link_statistics(&self) -> Option<RadioLinkStatistics> {
        self.inner.link_statistics().await
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(port: u8, ch: u8, d: &[u8]) -> Pending {
        let packet = Packet::new(port, ch, d.to_vec());
        let prefix = reply_prefix(&packet).expect("retryable");
        Pending::new(packet, prefix, Instant::now())
    }

    #[test]
    fn streams_are_not_retried_and_requests_are() {
        assert!(
            reply_prefix(&Packet::new(7, 0, vec![0; 14])).is_none(),
            "setpoint"
        );
        assert!(
            reply_prefix(&Packet::new(5, 2, vec![0; 10])).is_none(),
            "log data"
        );
        assert_eq!(
            reply_prefix(&Packet::new(5, 1, vec![7, 1, 2, 3])),
            Some(2),
            "append"
        );
        assert!(
            reply_prefix(&Packet::new(5, 1, vec![9, 1])).is_none(),
            "unknown command"
        );
        assert_eq!(reply_prefix(&Packet::new(2, 0, vec![2, 5, 0])), Some(3));
        assert_eq!(reply_prefix(&Packet::new(13, 1, vec![0])), Some(1));
        assert_eq!(reply_prefix(&Packet::new(2, 2, vec![4, 0, 9, 9])), Some(2));
    }

    #[tokio::test(start_paused = true)]
    async fn a_resent_request_yields_one_reply_and_lost_firsts_read_as_success() {
        let now = Instant::now();
        let mut s = State::default();
        let mut item = req(2, 0, &[2, 5, 0]);
        item.resends = 1;
        s.pending.push_back(item);
        let reply = Packet::new(2, 0, vec![2, 5, 0, 8, b'a', 0, b'b', 0]);
        assert!(on_downlink(&mut s, reply.clone(), now).is_some());
        // The duplicate of the resend is dropped; another item's reply is not.
        assert!(on_downlink(&mut s, reply, now).is_none());
        let other = Packet::new(2, 0, vec![2, 6, 0, 8, b'a', 0, b'c', 0]);
        assert!(on_downlink(&mut s, other, now).is_some());
        assert_eq!(s.duplicates_dropped, 1);

        let mut create = req(5, 1, &[6, 3, 1, 2]);
        create.resends = 1;
        s.pending.push_back(create);
        let eexist = Packet::new(5, 1, vec![6, 3, 17]);
        let got = on_downlink(&mut s, eexist, now).expect("passed on");
        assert_eq!(got.get_data(), &[6, 3, 0]);
        // A create that was never resent keeps its error.
        s.pending.push_back(req(5, 1, &[6, 4, 1, 2]));
        let got = on_downlink(&mut s, Packet::new(5, 1, vec![6, 4, 17]), now).unwrap();
        assert_eq!(got.get_data(), &[6, 4, 17]);
    }

    #[tokio::test(start_paused = true)]
    async fn a_resent_append_rebuilds_its_block_once_and_memory_is_retried() {
        assert_eq!(reply_prefix(&Packet::new(4, 0, vec![2, 1])), Some(2));
        assert_eq!(
            reply_prefix(&Packet::new(4, 1, vec![0, 0, 0, 0, 0, 20])),
            Some(5)
        );
        let now = Instant::now();
        let mut s = State::default();
        let create = Packet::new(5, 1, vec![6, 3]);
        let a1 = Packet::new(5, 1, vec![7, 3, 7, 10, 0]);
        let a2 = Packet::new(5, 1, vec![7, 3, 7, 11, 0]);
        for p in [&create, &a1, &a2] {
            track_blocks(&mut s.blocks, p);
        }
        // The block as asked: both variables once, whatever reached the firmware.
        let [delete, rebuilt] = rebuild_packets(&s.blocks, &a2)
            .expect("known block")
            .try_into()
            .expect("two variables: delete + create");
        assert_eq!(delete.get_data(), &[2, 3]);
        assert_eq!(rebuilt.get_data(), &[6, 3, 7, 10, 0, 7, 11, 0]);
        let mut append = req(5, 1, a2.get_data());
        append.resends = 1;
        append.rebuilt = true;
        s.pending.push_back(append);
        // EEXIST: the delete was lost, the append still waits.
        assert!(on_downlink(&mut s, Packet::new(5, 1, vec![6, 3, 17]), now).is_none());
        let got = on_downlink(&mut s, Packet::new(5, 1, vec![6, 3, 0]), now).expect("answer");
        assert_eq!(got.get_data(), &[7, 3, 0], "the create answers the append");
        // The first copy's late answer is not passed on a second time.
        assert!(on_downlink(&mut s, Packet::new(5, 1, vec![7, 3, 0]), now).is_none());
        track_blocks(&mut s.blocks, &Packet::new(5, 1, vec![5]));
        assert!(
            rebuild_packets(&s.blocks, &a2).is_none(),
            "reset forgets the blocks"
        );
    }

    /// The console's state block has 10 variables: a create carrying all of them would be 32
    /// bytes, more than CRTP's 30, and was never answered (the UDP soak's hang). Rebuilt, it
    /// is a create of nine and an append of the tenth; the append's reply answers once the
    /// create made the block.
    #[tokio::test(start_paused = true)]
    async fn a_rebuilt_block_of_ten_variables_fits_crtp_and_answers_after_its_last_append() {
        let now = Instant::now();
        let mut s = State::default();
        track_blocks(&mut s.blocks, &Packet::new(5, 1, vec![6, 1]));
        let mut last = None;
        for id in 0..10u8 {
            let a = Packet::new(5, 1, vec![7, 1, 5, 100 + id, 0]);
            track_blocks(&mut s.blocks, &a);
            last = Some(a);
        }
        let a10 = last.expect("ten appends");
        let packets = rebuild_packets(&s.blocks, &a10).expect("known block");
        assert_eq!(packets.len(), 3, "delete, create, append");
        assert!(packets.iter().all(|p| p.get_data().len() <= 30));
        assert_eq!(packets[1].get_data()[..2], [6, 1]);
        assert_eq!(packets[1].get_data().len(), 2 + 27);
        assert_eq!(packets[2].get_data(), &[7, 1, 5, 109, 0]);
        let mut append = req(5, 1, a10.get_data());
        append.resends = 1;
        append.rebuilt = true;
        append.rebuild_tail = 1;
        s.pending.push_back(append);
        // A round whose delete was lost: the create answers EEXIST, its append's reply does
        // not count.
        assert!(on_downlink(&mut s, Packet::new(5, 1, vec![6, 1, 17]), now).is_none());
        assert!(on_downlink(&mut s, Packet::new(5, 1, vec![7, 1, 7]), now).is_none());
        assert_eq!(s.pending.len(), 1, "still waiting");
        // The next round: created, then the tail append answers the client's append.
        assert!(on_downlink(&mut s, Packet::new(5, 1, vec![6, 1, 0]), now).is_none());
        let got = on_downlink(&mut s, Packet::new(5, 1, vec![7, 1, 0]), now).expect("answer");
        assert_eq!(got.get_data(), &[7, 1, 0]);
        assert!(s.pending.is_empty());
        // Late replies of the other rounds are dropped, not passed on.
        assert!(on_downlink(&mut s, Packet::new(5, 1, vec![6, 1, 0]), now).is_none());
        assert!(on_downlink(&mut s, Packet::new(5, 1, vec![7, 1, 0]), now).is_none());
    }
}

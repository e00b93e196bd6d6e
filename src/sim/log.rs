//! The log service (CRTP port 5): TOC on channel 0, block control on channel 1, data on
//! channel 2, with the firmware's limits (16 blocks, 128 variables in all, 26 payload bytes
//! per block) and errno replies. Data packets carry `[block, 24-bit ms timestamp, values…]`,
//! values in each element's fetch type, little-endian, packed.
//!
//! Pure: time comes in as milliseconds since boot.

use std::collections::BTreeMap;

use super::logvars::{self, LType, Telemetry, value_of_id};
use super::toc;

/// Firmware limits (`LOG_MAX_BLOCKS`, `LOG_MAX_OPS`, `LOG_MAX_LEN`).
pub const MAX_BLOCKS: usize = 16;
pub const MAX_OPS: usize = 128;
pub const MAX_BLOCK_BYTES: usize = 26;

const ENOENT: u8 = 2;
const E2BIG: u8 = 7;
const ENOEXEC: u8 = 8;
const ENOMEM: u8 = 12;
const EEXIST: u8 = 17;

const DELETE: u8 = 2;
const START: u8 = 3;
const STOP: u8 = 4;
const RESET: u8 = 5;
const CREATE_V2: u8 = 6;
const APPEND_V2: u8 = 7;
const START_V2: u8 = 8;

#[derive(Clone, Debug)]
struct Op {
    /// TOC id of the variable.
    var: u16,
    fetch: LType,
}

#[derive(Clone, Debug, Default)]
struct Block {
    ops: Vec<Op>,
    /// 0 = stopped.
    period_ms: u64,
    next_due_ms: u64,
}

impl Block {
    fn bytes(&self) -> usize {
        self.ops.iter().map(|o| o.fetch.size()).sum()
    }
}

/// Log blocks of one virtual Crazyflie. Outgoing packets are `(channel, payload)` pairs.
#[derive(Debug)]
pub struct LogServer {
    blocks: BTreeMap<u8, Block>,
    crc: u32,
}

impl Default for LogServer {
    fn default() -> Self {
        Self::new()
    }
}

impl LogServer {
    pub fn new() -> Self {
        Self {
            blocks: BTreeMap::new(),
            crc: toc::layout_crc(&logvars::table().toc),
        }
    }

    /// Number of defined blocks.
    #[cfg(test)]
    pub fn block_count(&self) -> usize {
        self.blocks.len()
    }

    fn op_count(&self) -> usize {
        self.blocks.values().map(|b| b.ops.len()).sum()
    }

    /// Handle a request on `channel`; replies are pushed to `out` as (channel, payload).
    pub fn handle(
        &mut self,
        channel: u8,
        data: &[u8],
        now_ms: u64,
        tm: &Telemetry,
        out: &mut Vec<(u8, Vec<u8>)>,
    ) {
        match channel {
            0 => {
                let tail = [MAX_BLOCKS as u8, MAX_OPS as u8];
                if let Some(reply) = toc::answer(data, &logvars::table().toc, self.crc, &tail) {
                    out.push((0, reply));
                }
            }
            1 => self.control(data, now_ms, tm, out),
            _ => {}
        }
    }

    fn control(&mut self, data: &[u8], now_ms: u64, tm: &Telemetry, out: &mut Vec<(u8, Vec<u8>)>) {
        let Some((&cmd, args)) = data.split_first() else {
            return;
        };
        let reply = |id: u8, err: u8| (1u8, vec![cmd, id, err]);
        if cmd == RESET {
            self.blocks.clear();
            out.push(reply(0, 0));
            return;
        }
        // Every other command names a block; without one the firmware would read garbage.
        let Some((&id, rest)) = args.split_first() else {
            return;
        };
        let err = match cmd {
            CREATE_V2 => self.create(id, rest),
            APPEND_V2 => self.append(id, rest),
            DELETE => match self.blocks.remove(&id) {
                Some(_) => 0,
                None => ENOENT,
            },
            START => match rest.first() {
                Some(&p) => self.start(id, p as u64 * 10, now_ms, tm, out),
                None => return,
            },
            START_V2 => match rest {
                [lo, hi, ..] => {
                    self.start(id, u16::from_le_bytes([*lo, *hi]) as u64, now_ms, tm, out)
                }
                _ => return,
            },
            STOP => match self.blocks.get_mut(&id) {
                Some(b) => {
                    b.period_ms = 0;
                    0
                }
                None => ENOENT,
            },
            _ => ENOEXEC,
        };
        // A single-shot start sends its data before the reply; keep the reply after it.
        out.push(reply(id, err));
    }

    fn create(&mut self, id: u8, elements: &[u8]) -> u8 {
        if self.blocks.contains_key(&id) {
            return EEXIST;
        }
        if self.blocks.len() >= MAX_BLOCKS {
            return ENOMEM;
        }
        self.blocks.insert(id, Block::default());
        let err = self.append(id, elements);
        if err != 0 {
            self.blocks.remove(&id);
        }
        err
    }

    fn append(&mut self, id: u8, elements: &[u8]) -> u8 {
        let ops_used = self.op_count();
        let Some(block) = self.blocks.get_mut(&id) else {
            return ENOENT;
        };
        let mut new_ops = Vec::new();
        let mut bytes = block.bytes();
        for el in elements.chunks(3) {
            let &[ty, lo, hi] = el else {
                return ENOENT;
            };
            let var = u16::from_le_bytes([lo, hi]);
            // id 0xFFFF (raw memory) and unknown ids are not served.
            let Some(&stored) = logvars::table().types.get(var as usize) else {
                return ENOENT;
            };
            // The low nibble is the fetch type; 0 means "as stored".
            let fetch = match ty & 0x0F {
                0 => stored,
                code => match LType::from_code(code) {
                    Some(t) => t,
                    None => return ENOENT,
                },
            };
            bytes += fetch.size();
            if bytes > MAX_BLOCK_BYTES {
                return E2BIG;
            }
            if ops_used + new_ops.len() >= MAX_OPS {
                return ENOMEM;
            }
            new_ops.push(Op { var, fetch });
        }
        block.ops.extend(new_ops);
        0
    }

    fn start(
        &mut self,
        id: u8,
        period_ms: u64,
        now_ms: u64,
        tm: &Telemetry,
        out: &mut Vec<(u8, Vec<u8>)>,
    ) -> u8 {
        let Some(block) = self.blocks.get_mut(&id) else {
            return ENOENT;
        };
        if period_ms == 0 {
            block.period_ms = 0;
            out.push((2, encode(id, block, now_ms, tm)));
        } else {
            block.period_ms = period_ms;
            block.next_due_ms = now_ms + period_ms;
        }
        0
    }

    /// Emit the data packets of every running block due at `now_ms`.
    pub fn tick(&mut self, now_ms: u64, tm: &Telemetry, out: &mut Vec<(u8, Vec<u8>)>) {
        for (&id, block) in self.blocks.iter_mut() {
            if block.period_ms == 0 || now_ms < block.next_due_ms {
                continue;
            }
            out.push((2, encode(id, block, now_ms, tm)));
            block.next_due_ms += block.period_ms;
            if block.next_due_ms <= now_ms {
                block.next_due_ms = now_ms + block.period_ms;
            }
        }
    }
}

fn encode(id: u8, block: &Block, now_ms: u64, tm: &Telemetry) -> Vec<u8> {
    let mut out = Vec::with_capacity(4 + block.bytes());
    out.push(id);
    out.extend_from_slice(&(now_ms as u32 & 0x00FF_FFFF).to_le_bytes()[..3]);
    for op in &block.ops {
        op.fetch.encode(value_of_id(op.var, tm), &mut out);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::logvars::L;

    fn el(var: L) -> [u8; 3] {
        let id = var.id().to_le_bytes();
        [
            logvars::table().types[var.id() as usize] as u8,
            id[0],
            id[1],
        ]
    }

    fn run(s: &mut LogServer, data: &[u8], now_ms: u64) -> Vec<(u8, Vec<u8>)> {
        let mut out = Vec::new();
        s.handle(1, data, now_ms, &Telemetry::default(), &mut out);
        out
    }

    #[test]
    fn block_lifecycle_and_errnos() {
        let mut s = LogServer::new();
        assert_eq!(run(&mut s, &[6, 0], 0), [(1, vec![6, 0, 0])]);
        assert_eq!(run(&mut s, &[6, 0], 0), [(1, vec![6, 0, EEXIST])]);
        let mut append = vec![7, 0];
        append.extend(el(L::SeX));
        append.extend(el(L::SeZ));
        assert_eq!(run(&mut s, &append, 0), [(1, vec![7, 0, 0])]);
        assert_eq!(
            run(&mut s, &[7, 0, 7, 0xFF, 0xFF], 0),
            [(1, vec![7, 0, ENOENT])]
        );
        assert_eq!(run(&mut s, &[3, 9, 1], 0), [(1, vec![3, 9, ENOENT])]);
        assert_eq!(run(&mut s, &[3, 0, 1], 0), [(1, vec![3, 0, 0])]);
        let mut out = Vec::new();
        let tm = Telemetry {
            est_pos_m: [1.0, 2.0, 0.5],
            ..Telemetry::default()
        };
        s.tick(5, &tm, &mut out);
        assert!(out.is_empty());
        s.tick(10, &tm, &mut out);
        assert_eq!(out.len(), 1);
        let (ch, d) = &out[0];
        assert_eq!(*ch, 2);
        assert_eq!(&d[..4], &[0, 10, 0, 0]);
        assert_eq!(f32::from_le_bytes([d[4], d[5], d[6], d[7]]), 1.0);
        assert_eq!(f32::from_le_bytes([d[8], d[9], d[10], d[11]]), 0.5);
        assert_eq!(run(&mut s, &[4, 0], 12), [(1, vec![4, 0, 0])]);
        assert_eq!(run(&mut s, &[2, 0], 12), [(1, vec![2, 0, 0])]);
        assert_eq!(run(&mut s, &[2, 0], 12), [(1, vec![2, 0, ENOENT])]);
        assert_eq!(run(&mut s, &[99, 0], 12), [(1, vec![99, 0, ENOEXEC])]);
        assert_eq!(run(&mut s, &[5], 12), [(1, vec![5, 0, 0])]);
        assert!(run(&mut s, &[3], 12).is_empty());
    }

    #[test]
    fn enforces_size_and_count_limits() {
        let mut s = LogServer::new();
        let mut create = vec![6, 1];
        for _ in 0..5 {
            create.extend(el(L::SeX));
        }
        assert_eq!(run(&mut s, &create, 0), [(1, vec![6, 1, 0])]);
        let mut more = vec![7, 1];
        more.extend(el(L::SeY));
        assert_eq!(run(&mut s, &more, 0), [(1, vec![7, 1, 0])]);
        assert_eq!(run(&mut s, &more, 0), [(1, vec![7, 1, E2BIG])]);
        for id in 2..(MAX_BLOCKS as u8 + 1) {
            assert_eq!(run(&mut s, &[6, id], 0), [(1, vec![6, id, 0])]);
        }
        assert_eq!(run(&mut s, &[6, 40], 0), [(1, vec![6, 40, ENOMEM])]);
        assert_eq!(s.block_count(), MAX_BLOCKS);
    }

    #[test]
    fn fetch_type_converts_float_to_half() {
        let mut s = LogServer::new();
        let id = L::SeZ.id().to_le_bytes();
        assert_eq!(
            run(&mut s, &[6, 3, 8 | (7 << 4), id[0], id[1]], 0),
            [(1, vec![6, 3, 0])]
        );
        let mut out = Vec::new();
        let tm = Telemetry {
            est_pos_m: [0.0, 0.0, 1.5],
            ..Telemetry::default()
        };
        s.handle(1, &[3, 3, 0], 0, &tm, &mut out);
        assert_eq!(out[0].1, vec![3, 0, 0, 0, 0x00, 0x3E]);
    }
}

//! The memory service (CRTP port 4): channel 0 lists the memories, channel 1 reads and
//! channel 2 writes them. The virtual Crazyflie has one memory, the high-level commander's
//! trajectory memory (type TRAJ), so that cflib's `get_mems(MemoryElement.TYPE_TRAJ)` and
//! trajectory upload work; its bytes live in [`Trajectories`].
//!
//! Layouts (`crtp_mem.c`, cflib `mem/__init__.py`): `[1]` → `[1, count]`; `[2, id]` →
//! `[2, id, type, size u32, serial 8 bytes]`; read `[id, addr u32, len]` →
//! `[id, addr u32, status, data…]`; write `[id, addr u32, data…]` → `[id, addr u32,
//! status]`, status 0 or EIO. The firmware asserts (reboots) on an unknown memory id; here
//! such requests get EIO (reads/writes) or a bare `[2, id]` (info), and a read longer than
//! fits in one packet gets EIO.

use super::trajectory::{MEMORY_BYTES, Trajectories};

/// Memory type of the trajectory memory (cflib `MemoryElement.TYPE_TRAJ`).
pub const TYPE_TRAJ: u8 = 0x12;
const CMD_GET_NBR: u8 = 1;
const CMD_GET_INFO: u8 = 2;
const EIO: u8 = 5;
/// Longest read answer: 30-byte payload minus the 6-byte header.
const MAX_READ: usize = 24;
const TRAJ_ID: u8 = 0;

/// Answer a memory request; replies go to `out` as (channel, payload).
pub fn handle(channel: u8, data: &[u8], traj: &mut Trajectories, out: &mut Vec<(u8, Vec<u8>)>) {
    match channel {
        0 => match data {
            [CMD_GET_NBR, ..] => out.push((0, vec![CMD_GET_NBR, 1])),
            [CMD_GET_INFO, TRAJ_ID, ..] => {
                let mut r = vec![CMD_GET_INFO, TRAJ_ID, TYPE_TRAJ];
                r.extend_from_slice(&(MEMORY_BYTES as u32).to_le_bytes());
                r.extend_from_slice(&[0; 8]);
                out.push((0, r));
            }
            [CMD_GET_INFO, id, ..] => out.push((0, vec![CMD_GET_INFO, *id])),
            _ => {}
        },
        1 => {
            let [id, a0, a1, a2, a3, len, ..] = *data else {
                return;
            };
            let addr = u32::from_le_bytes([a0, a1, a2, a3]);
            let mut r = vec![id, a0, a1, a2, a3];
            match (id, len as usize) {
                (TRAJ_ID, n) if n <= MAX_READ => match traj.read(addr, n) {
                    Some(bytes) => {
                        r.push(0);
                        r.extend_from_slice(bytes);
                    }
                    None => r.push(EIO),
                },
                _ => r.push(EIO),
            }
            out.push((1, r));
        }
        2 => {
            let [id, a0, a1, a2, a3, ref payload @ ..] = *data else {
                return;
            };
            let addr = u32::from_le_bytes([a0, a1, a2, a3]);
            let ok = id == TRAJ_ID && traj.write(addr, payload);
            out.push((2, vec![id, a0, a1, a2, a3, if ok { 0 } else { EIO }]));
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_reads_and_writes_the_trajectory_memory() {
        let mut t = Trajectories::default();
        let mut out = Vec::new();
        handle(0, &[1], &mut t, &mut out);
        assert_eq!(out.pop(), Some((0, vec![1, 1])));
        handle(0, &[2, 0], &mut t, &mut out);
        assert_eq!(
            out.pop(),
            Some((0, vec![2, 0, 0x12, 0, 0x10, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]))
        );
        handle(0, &[2, 7], &mut t, &mut out);
        assert_eq!(out.pop(), Some((0, vec![2, 7])));
        handle(2, &[0, 8, 0, 0, 0, 1, 2, 3], &mut t, &mut out);
        assert_eq!(out.pop(), Some((2, vec![0, 8, 0, 0, 0, 0])));
        handle(1, &[0, 7, 0, 0, 0, 5], &mut t, &mut out);
        assert_eq!(out.pop(), Some((1, vec![0, 7, 0, 0, 0, 0, 0, 1, 2, 3, 0])));
        // Past the end, unknown memory, too long a read: EIO.
        handle(2, &[0, 0xFF, 0x0F, 0, 0, 1, 2], &mut t, &mut out);
        assert_eq!(out.pop().map(|(_, d)| d[5]), Some(EIO));
        handle(2, &[3, 0, 0, 0, 0, 1], &mut t, &mut out);
        assert_eq!(out.pop().map(|(_, d)| d[5]), Some(EIO));
        handle(1, &[0, 0, 0, 0, 0, 25], &mut t, &mut out);
        assert_eq!(out.pop(), Some((1, vec![0, 0, 0, 0, 0, EIO])));
        // Truncated requests: no answer.
        handle(1, &[0, 0, 0], &mut t, &mut out);
        handle(2, &[0, 0], &mut t, &mut out);
        assert!(out.is_empty());
    }
}

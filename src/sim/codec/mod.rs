//! Decoding of host → Crazyflie CRTP packets into typed requests, with the firmware's wire
//! units kept (degrees, legacy signs, 16-bit thrust, mm): converting them is the firmware
//! emulation's job, not the decoder's. Byte layouts follow the protocol reference (CRTP
//! §1–§4); all little-endian and packed.
//!
//! The decoder never panics: a packet that is truncated, oversized (> 30 payload bytes) or
//! addressed to an unknown port/channel/command decodes to [`Uplink::Ignored`] with the
//! reason, and the server then does what the firmware does with such packets (nothing).
//! Log and param protocol requests are passed on as raw bytes: their servers answer
//! malformed requests themselves, as the firmware does.

use crazyflie_lib::crazyflie_link::Packet;

mod high_level;
mod quat;
mod setpoints;

pub use high_level::{HlCommand, HlTiming};
pub use quat::{compress_quaternion, decompress_quaternion};
pub use setpoints::{Generic, Rpyt};

/// Largest CRTP payload (firmware `CRTP_MAX_DATA_SIZE`).
pub const MAX_PAYLOAD: usize = 30;

/// Build a packet from wire bytes (`[header, payload…]`). `None` for an empty datagram
/// (crazyflie-link's `From<Vec<u8>>` would panic on it).
pub fn packet_from_wire(bytes: &[u8]) -> Option<Packet> {
    if bytes.is_empty() {
        None
    } else {
        Some(Packet::from(bytes.to_vec()))
    }
}

/// Wire bytes of a packet (`[header, payload…]`).
pub fn packet_to_wire(packet: &Packet) -> Vec<u8> {
    let mut v = Vec::with_capacity(1 + packet.get_data().len());
    v.push(packet.get_header());
    v.extend_from_slice(packet.get_data());
    v
}

/// A decoded uplink packet.
#[derive(Clone, Debug, PartialEq)]
pub enum Uplink {
    /// Port 15 ch 0: reply with the identical packet.
    Echo(Vec<u8>),
    /// Port 15 ch 1: reply with the "Bitcraze Crazyflie" banner.
    Source,
    /// Port 13 ch 1 command byte (0 protocol, 1 firmware version, 2 device type).
    PlatformVersion(u8),
    /// Port 13 ch 0: `[cmd, args…]` (continuous wave, LED, deprecated arm/recover).
    PlatformCommand(Vec<u8>),
    /// Port 5 (log): channel and raw payload.
    Log { channel: u8, data: Vec<u8> },
    /// Port 2 (param): channel and raw payload.
    Param { channel: u8, data: Vec<u8> },
    /// Port 4 (memory): channel and raw payload.
    Memory { channel: u8, data: Vec<u8> },
    /// Port 3 ch 0: legacy roll/pitch/yaw-rate/thrust (wire values: pitch as sent).
    Rpyt(Rpyt),
    /// Port 7 ch 0: generic setpoint.
    Generic(Generic),
    /// Port 7 ch 1 `[0, u32]`: notify setpoint stop (relax priority).
    NotifySetpointStop { remain_valid_ms: u32 },
    /// Port 8: high-level commander command; `raw` is the whole payload (for the reply).
    HighLevel { command: HlCommand, raw: Vec<u8> },
    /// Port 6 ch 0: external position, m.
    ExternalPosition([f32; 3]),
    /// Port 6 ch 1 type 8: external pose, position m and quaternion (x, y, z, w).
    ExternalPose { position: [f32; 3], quat: [f32; 4] },
    /// Port 9 ch 0 `[0x0C]` or a single-bit query `[1..=11]`.
    SupervisorInfo(u8),
    /// Port 9 ch 1 `[1, 0|1]`.
    Arm(bool),
    /// Port 9 ch 1 `[2]`.
    CrashRecovery,
    /// Port 9 ch 1 `[3]` or port 6 ch 1 `[3]`.
    EmergencyStop,
    /// Port 9 ch 1 `[4]` or port 6 ch 1 `[4]`.
    EmergencyStopWatchdog,
    /// Nothing to do, and why.
    Ignored(&'static str),
}

/// Little-endian reader over a payload; every read is checked.
pub(super) struct Rd<'a> {
    b: &'a [u8],
}

impl<'a> Rd<'a> {
    pub(super) fn new(b: &'a [u8]) -> Self {
        Self { b }
    }
    pub(super) fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let (head, tail) = self.b.split_first_chunk::<N>()?;
        self.b = tail;
        Some(*head)
    }
    pub(super) fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|b| b[0])
    }
    pub(super) fn u16(&mut self) -> Option<u16> {
        self.take().map(u16::from_le_bytes)
    }
    pub(super) fn i16(&mut self) -> Option<i16> {
        self.take().map(i16::from_le_bytes)
    }
    pub(super) fn u32(&mut self) -> Option<u32> {
        self.take().map(u32::from_le_bytes)
    }
    pub(super) fn f32(&mut self) -> Option<f32> {
        self.take().map(f32::from_le_bytes)
    }
    pub(super) fn f3(&mut self) -> Option<[f32; 3]> {
        Some([self.f32()?, self.f32()?, self.f32()?])
    }
    pub(super) fn i3(&mut self) -> Option<[i16; 3]> {
        Some([self.i16()?, self.i16()?, self.i16()?])
    }
    pub(super) fn is_empty(&self) -> bool {
        self.b.is_empty()
    }
}

/// Decode one uplink packet.
pub fn decode(packet: &Packet) -> Uplink {
    let data: &[u8] = packet.get_data();
    if data.len() > MAX_PAYLOAD {
        return Uplink::Ignored("oversized packet");
    }
    let (port, channel) = (packet.get_port(), packet.get_channel());
    let raw = || data.to_vec();
    match (port, channel) {
        (15, 0) => Uplink::Echo(raw()),
        (15, 1) => Uplink::Source,
        (15, _) => Uplink::Ignored("link sink / null packet"),
        (13, 1) => match data.first() {
            Some(&cmd) => Uplink::PlatformVersion(cmd),
            None => Uplink::Ignored("empty platform version request"),
        },
        (13, 0) => Uplink::PlatformCommand(raw()),
        (13, _) => Uplink::Ignored("platform app channel (no app running)"),
        (5, channel) => Uplink::Log {
            channel,
            data: raw(),
        },
        (2, channel) => Uplink::Param {
            channel,
            data: raw(),
        },
        (4, channel) => Uplink::Memory {
            channel,
            data: raw(),
        },
        (3, 0) => setpoints::decode_rpyt(data),
        (7, 0) => setpoints::decode_generic(data),
        (7, 1) => {
            let mut r = Rd::new(data);
            match (r.u8(), r.u32()) {
                (Some(0), Some(remain_valid_ms)) => Uplink::NotifySetpointStop { remain_valid_ms },
                _ => Uplink::Ignored("unknown or short generic meta command"),
            }
        }
        (8, 0) => match high_level::decode_high_level(data) {
            Some(command) => Uplink::HighLevel {
                command,
                raw: raw(),
            },
            None => Uplink::Ignored("short high-level commander packet"),
        },
        (6, 0) => match Rd::new(data).f3() {
            Some(p) => Uplink::ExternalPosition(p),
            None => Uplink::Ignored("short external position"),
        },
        (6, 1) => decode_localization_generic(data),
        (9, 0) => match data.first() {
            Some(&cmd) if (1..=0x0C).contains(&cmd) => Uplink::SupervisorInfo(cmd),
            _ => Uplink::Ignored("unknown supervisor info query"),
        },
        (9, 1) => match data {
            [1, arm, ..] => Uplink::Arm(*arm != 0),
            [2, ..] => Uplink::CrashRecovery,
            [3, ..] => Uplink::EmergencyStop,
            [4, ..] => Uplink::EmergencyStopWatchdog,
            _ => Uplink::Ignored("unknown supervisor command"),
        },
        _ => Uplink::Ignored("no service on this port/channel"),
    }
}

fn decode_localization_generic(data: &[u8]) -> Uplink {
    match data.split_first() {
        Some((3, _)) => Uplink::EmergencyStop,
        Some((4, _)) => Uplink::EmergencyStopWatchdog,
        Some((8, body)) => {
            let mut r = Rd::new(body);
            match (r.f3(), r.f32(), r.f32(), r.f32(), r.f32()) {
                (Some(position), Some(x), Some(y), Some(z), Some(w)) => Uplink::ExternalPose {
                    position,
                    quat: [x, y, z, w],
                },
                _ => Uplink::Ignored("short external pose"),
            }
        }
        _ => Uplink::Ignored("unsupported localization message"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn pk(port: u8, ch: u8, data: &[u8]) -> Packet {
        Packet::new(port, ch, data.to_vec())
    }

    #[test]
    fn decodes_client_layouts() {
        // crazyflie-lib setpoint_hover(0.1, -0.2, 30, 0.5)
        let mut d = vec![10u8];
        for v in [0.1f32, -0.2, 30.0, 0.5] {
            d.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(
            decode(&pk(7, 0, &d)),
            Uplink::Generic(Generic::Hover {
                vx: 0.1,
                vy: -0.2,
                yaw_rate: 30.0,
                z: 0.5,
                legacy: false
            })
        );
        // cflib-style header with bits 2-3 set still decodes by mask.
        let wire = [0x3Cu8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x10, 0x27];
        let p = packet_from_wire(&wire).expect("non-empty");
        assert_eq!(
            decode(&p),
            Uplink::Rpyt(Rpyt {
                roll: 0.0,
                pitch: 0.0,
                yaw: 0.0,
                thrust: 10000
            })
        );
        assert_eq!(decode(&pk(9, 1, &[3])), Uplink::EmergencyStop);
        assert_eq!(decode(&pk(6, 1, &[4])), Uplink::EmergencyStopWatchdog);
        assert!(matches!(decode(&pk(7, 0, &[10, 1, 2])), Uplink::Ignored(_)));
        assert!(matches!(decode(&pk(7, 0, &[0, 1])), Uplink::Ignored(_)));
        assert!(packet_from_wire(&[]).is_none());
    }

    proptest! {
        // Regressions live next to this file, not in a folder at the top of the repository.
        #![proptest_config(ProptestConfig { failure_persistence: Some(Box::new(proptest::test_runner::FileFailurePersistence::WithSource("proptest-regressions"))), ..ProptestConfig::default() })]

        #[test]
        fn decoder_never_panics(header in any::<u8>(), data in proptest::collection::vec(any::<u8>(), 0..40)) {
            let mut wire = vec![header];
            wire.extend_from_slice(&data);
            let p = packet_from_wire(&wire).expect("non-empty");
            let decoded = decode(&p);
            if data.len() > MAX_PAYLOAD {
                prop_assert_eq!(decoded, Uplink::Ignored("oversized packet"));
            }
        }

    }
}

//! Fuzzing the virtual Crazyflie: 10⁵ random packets into it in-process, then a full
//! crazyflie-lib connect, parameter reads and a log stream to prove it still answers; and
//! 10⁴ random datagrams at a running `cfswarm sim`, after which crazyflie-lib connects to
//! it over UDP. Inputs: random bytes with any header; well-formed headers on every port and
//! channel with random payloads; parameter writes of random values (random bytes, and
//! extreme numbers: NaN, ±inf, 0, negative, huge) to every parameter; log block commands;
//! memory writes; high-level commands. Deterministic (seeded xorshift), so a failure
//! reproduces.

mod link_support;

use std::time::Duration;

use cfswarm::link;
use cfswarm::link::sim::connect_handle;
use cfswarm::profile::LinkUri;
use cfswarm::sim::{VirtualParams, spawn};
use crazyflie_lib::Crazyflie;
use crazyflie_lib::crazyflie_link::Packet;
use crazyflie_lib::subsystems::log::LogPeriod;
use link_support::{SimProcess, TEST_PORTS};

/// xorshift32: small, seeded, good enough to spread bytes.
struct Rng(u32);

impl Rng {
    fn next(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }
    fn byte(&mut self) -> u8 {
        self.next() as u8
    }
    fn below(&mut self, n: u32) -> u32 {
        self.next() % n.max(1)
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.byte()).collect()
    }
}

/// Values that break naive arithmetic, as little-endian f32 bytes.
const NASTY_F32: [f32; 9] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    0.0,
    -1.0,
    -1e30,
    1e30,
    f32::MIN_POSITIVE,
    65535.0,
];

/// One fuzz packet as wire bytes (`[header, payload…]`), drawn from a mix of shapes.
fn fuzz_packet(r: &mut Rng, param_count: u16, log_count: u16) -> Vec<u8> {
    let port = r.below(16) as u8;
    let ch = r.below(4) as u8;
    // Client headers carry link bits 2-3; the decoder must mask them.
    let header = (port << 4) | ch | ((r.below(4) as u8) << 2);
    let mut wire = vec![header];
    match r.below(8) {
        // Random bytes, any header, any length up to past the limit.
        0 => {
            wire[0] = r.byte();
            let n = r.below(34) as usize;
            wire.extend(r.bytes(n));
        }
        // Parameter write of random bytes or a nasty float to a real parameter.
        1 | 2 => {
            wire[0] = 0x2C | 2;
            let id = r.below(param_count as u32 + 2) as u16;
            wire.extend(id.to_le_bytes());
            if r.below(2) == 0 {
                wire.extend(NASTY_F32[r.below(NASTY_F32.len() as u32) as usize].to_le_bytes());
            } else {
                let n = r.below(5) as usize;
                wire.extend(r.bytes(n));
            }
        }
        // Parameter read / misc (persistent store, defaults, set by name).
        3 => {
            wire[0] = 0x20 | r.below(4) as u8;
            wire.push(r.below(9) as u8);
            let id = r.below(param_count as u32 + 2) as u16;
            wire.extend(id.to_le_bytes());
            let n = r.below(6) as usize;
            wire.extend(r.bytes(n));
        }
        // Log block commands with real variable ids.
        4 => {
            wire[0] = 0x51;
            wire.push(r.below(9) as u8);
            wire.push(r.below(20) as u8);
            for _ in 0..r.below(6) {
                wire.push(r.byte());
                wire.extend((r.below(log_count as u32 + 2) as u16).to_le_bytes());
            }
        }
        // High-level commander and memory: random commands with random payloads.
        5 => {
            wire[0] = if r.below(2) == 0 {
                0x80
            } else {
                0x40 | r.below(3) as u8
            };
            wire.push(r.below(14) as u8);
            let n = r.below(29) as usize;
            wire.extend(r.bytes(n));
        }
        // Well-formed header, random payload.
        _ => {
            let n = r.below(31) as usize;
            wire.extend(r.bytes(n));
        }
    }
    wire
}

/// TOC sizes as served (from TOC_INFO).
async fn toc_sizes(cf: &Crazyflie) -> (u16, u16) {
    (cf.param.names().len() as u16, cf.log.names().len() as u16)
}

/// The client-side proof that a drone still works: parameter read and write, a log stream.
async fn still_answers(cf: &Crazyflie) {
    let kp: f32 = cf.param.get("pid_rate.roll_kp").await.expect("param read");
    assert!(kp.is_finite() || kp.is_nan());
    cf.param.set("ring.effect", 3u8).await.expect("param write");
    let effect: u8 = cf.param.get("ring.effect").await.expect("read back");
    assert_eq!(effect, 3);
    let mut block = cf.log.create_block().await.expect("block");
    block.add_variable("pm.vbat").await.expect("var");
    let stream = block
        .start(LogPeriod::from_millis(10).expect("period"))
        .await
        .expect("start");
    let d = tokio::time::timeout(Duration::from_secs(2), stream.next())
        .await
        .expect("log data in time")
        .expect("log data");
    assert!(d.data.contains_key("pm.vbat"));
}

#[tokio::test(start_paused = true)]
async fn a_hundred_thousand_random_packets_leave_the_drone_answering() {
    let handle = spawn(VirtualParams::new("fuzz", [0.0; 3], 0.0));
    let cf = connect_handle(&handle).await.expect("first connect");
    let (params, logs) = toc_sizes(&cf).await;
    drop(cf);
    let mut r = Rng(0x5EED_1234);
    let mut sent = 0u32;
    while sent < 100_000 {
        for _ in 0..500 {
            let wire = fuzz_packet(&mut r, params, logs);
            let pk = Packet::from(wire);
            assert!(handle.send(pk), "the virtual Crazyflie stopped");
            sent += 1;
        }
        // Let the firmware run a little between bursts and drain what it sent.
        tokio::time::sleep(Duration::from_millis(2)).await;
        while handle.try_recv().is_some() {}
    }
    tokio::time::sleep(Duration::from_millis(50)).await;
    while handle.try_recv().is_some() {}
    assert!(handle.is_running(), "the virtual Crazyflie's task ended");
    let truth = handle.truth_now();
    assert!(truth.position_m.iter().all(|v| v.is_finite()), "{truth:?}");
    // A new client connects from scratch (TOCs, log reset, memories) and is served.
    let cf = connect_handle(&handle)
        .await
        .expect("connect after the fuzz");
    still_answers(&cf).await;
    println!(
        "{sent} packets; drone at {:?}, supervisor {:?}",
        truth.position_m, truth.supervisor
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ten_thousand_random_datagrams_at_cfswarm_sim_leave_it_answering() {
    let server = SimProcess::start(1, None, TEST_PORTS);
    let port = server.port(0);
    let uri = LinkUri::parse(&server.uri(0)).expect("uri");
    let socket = tokio::net::UdpSocket::bind("127.0.0.1:0")
        .await
        .expect("bind");
    socket.connect(("127.0.0.1", port)).await.expect("connect");
    let mut r = Rng(0x0D47_A6A3);
    // Sizes of the served TOCs (from a first connect) aim the param/log shapes.
    let (cf, _probe) = link::connect(&uri, &link_support::link_env(), Duration::from_secs(20))
        .await
        .expect("connect before");
    let (params, logs) = toc_sizes(&cf).await;
    drop(cf);
    let mut buf = [0u8; 64];
    for i in 0..10_000u32 {
        let mut wire = fuzz_packet(&mut r, params, logs);
        // Some datagrams are not CRTP at all: empty-ish, hello/bye, huge.
        match i % 97 {
            0 => wire = vec![0xF3],
            1 => wire = vec![0xFF],
            2 => wire = r.bytes(200),
            _ => {}
        }
        // Power-off commands would (rightly) silence the drone: keep the STM32 on.
        if wire.len() >= 3 && wire[0] == 0xFF && wire[1] == 0xFE {
            wire[2] = 0x03;
        }
        let _ = socket.send(&wire).await;
        if i % 100 == 0 {
            // Pace a little and drain, as a client would read its replies.
            tokio::time::sleep(Duration::from_millis(1)).await;
            while let Ok(Ok(_)) =
                tokio::time::timeout(Duration::from_micros(100), socket.recv(&mut buf)).await
            {
            }
        }
    }
    drop(socket);
    tokio::time::sleep(Duration::from_millis(200)).await;
    let mut server = server;
    assert!(
        server.is_running(),
        "cfswarm sim died:\n{}",
        server.stderr_after_exit()
    );
    let (cf, _probe) = link::connect(&uri, &link_support::link_env(), Duration::from_secs(20))
        .await
        .expect("connect after the fuzz");
    still_answers(&cf).await;
    assert!(server.is_running());
}

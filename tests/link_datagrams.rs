//! The UDP path datagram by datagram, in-process on real time: what `UdpConnection` accepts
//! (only its peer's datagrams, 1–31 bytes; empty and oversized ones are skipped), how it
//! reports a peer with nothing listening on either side of the socket, and what
//! `SimServer` (the engine of `cfswarm sim`) does with probes, CrazySim's hello/bye and
//! garbage: replies from the drone's own port, each to the client whose request caused it
//! (unsolicited ones to the client that spoke last), a Crazyflie on the same port keeps
//! working, and a cut drone closes its socket so its client notices.

mod link_support;

use std::net::SocketAddr;
use std::time::Duration;

use cfswarm::link;
use cfswarm::link::server::SimServer;
use cfswarm::link::udp::UdpConnection;
use cfswarm::profile::LinkUri;
use cfswarm::sim::VirtualParams;
use crazyflie_lib::crazyflie_link::{ConnectionStatus, ConnectionTrait, Packet};
use crazyflie_lib::subsystems::log::LogPeriod;
use tokio::net::UdpSocket;
use tokio::time::{sleep, timeout};

async fn local_socket() -> (UdpSocket, SocketAddr) {
    let s = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let a = s.local_addr().expect("addr");
    (s, a)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_client_takes_only_its_peers_crtp_datagrams() {
    let (peer, peer_addr) = local_socket().await;
    let conn = UdpConnection::open("127.0.0.1", peer_addr.port())
        .await
        .expect("open");
    // The client speaks first, so the peer learns its address.
    conn.send_packet(Packet::from(vec![0xD1, 0x00]))
        .await
        .expect("send");
    let mut buf = [0u8; 64];
    let (n, client) = peer.recv_from(&mut buf).await.expect("request");
    assert_eq!(&buf[..n], &[0xD1, 0x00], "one packet per datagram, as sent");

    let (stranger, _) = local_socket().await;
    stranger
        .send_to(&[0x00, b'x'], client)
        .await
        .expect("stranger");
    peer.send_to(&[], client).await.expect("empty");
    peer.send_to(&[0x50; 40], client).await.expect("oversized");
    peer.send_to(&[0x00, b'h', b'i'], client)
        .await
        .expect("valid");
    let mut thirty = vec![0x00u8];
    thirty.extend([b'z'; 30]);
    peer.send_to(&thirty, client).await.expect("31 bytes");

    let got = timeout(Duration::from_secs(1), conn.recv_packet())
        .await
        .expect("a packet")
        .expect("link up");
    assert_eq!((got.get_port(), got.get_data().as_slice()), (0, &b"hi"[..]));
    let got = timeout(Duration::from_secs(1), conn.recv_packet())
        .await
        .expect("a packet")
        .expect("link up");
    assert_eq!(got.get_data().len(), 30, "a full 30-byte payload passes");
    assert!(
        timeout(Duration::from_millis(200), conn.recv_packet())
            .await
            .is_err(),
        "the stranger's datagram was not taken"
    );
    assert!(matches!(conn.status().await, ConnectionStatus::Connected));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nothing_listening_is_reported_whichever_call_sees_it_first() {
    let (s, addr) = local_socket().await;
    drop(s);
    // Send side: the ICMP error of the first datagram comes back on the second send.
    let conn = UdpConnection::open("127.0.0.1", addr.port())
        .await
        .expect("open");
    conn.send_packet(Packet::from(vec![0xD1, 0x00]))
        .await
        .expect("the first send goes out");
    sleep(Duration::from_millis(50)).await;
    assert!(
        conn.send_packet(Packet::from(vec![0xD1, 0x00]))
            .await
            .is_err()
    );
    let reason = timeout(Duration::from_secs(1), conn.wait_close())
        .await
        .expect("closed");
    println!("send side: `{reason}`");
    assert!(
        reason.contains("nothing is listening") && reason.contains(&addr.port().to_string()),
        "{reason}"
    );
    assert!(
        conn.recv_packet().await.is_err(),
        "a closed link stays closed"
    );

    // Receive side: the same reason.
    let conn = UdpConnection::open("127.0.0.1", addr.port())
        .await
        .expect("open");
    conn.send_packet(Packet::from(vec![0xD1, 0x00]))
        .await
        .expect("send");
    assert!(
        timeout(Duration::from_secs(1), conn.recv_packet())
            .await
            .expect("fails at once")
            .is_err()
    );
    match conn.status().await {
        ConnectionStatus::Disconnected(r) => {
            println!("receive side: `{r}`");
            assert!(r.contains("nothing is listening"), "{r}");
        }
        other => panic!("{other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_server_answers_probes_ignores_garbage_and_keeps_its_client() {
    let server = SimServer::start(
        "127.0.0.1",
        0,
        vec![VirtualParams::new("dgram", [0.0; 3], 0.0)],
    )
    .await
    .expect("serve");
    let addr = server.drones[0].1;

    // A Crazyflie connects and streams a log block.
    let uri = LinkUri::parse(&format!("udp://{addr}")).expect("uri");
    let (cf, _probe) = link::connect(&uri, &link_support::link_env(), Duration::from_secs(5))
        .await
        .expect("connect");
    let mut block = cf.log.create_block().await.expect("block");
    block.add_variable("stateEstimate.z").await.expect("z");
    let stream = block
        .start(LogPeriod::from_millis(10).expect("p"))
        .await
        .expect("start");
    stream.next().await.expect("streaming");

    // A scanner and a CrazySim-style client on other sockets.
    let (other, _) = local_socket().await;
    let mut buf = [0u8; 64];
    other.send_to(&[0xFF], addr).await.expect("probe");
    let (n, from) = timeout(Duration::from_secs(1), other.recv_from(&mut buf))
        .await
        .expect("the probe is answered")
        .expect("recv");
    assert_eq!(&buf[..n], &[0xFF]);
    assert_eq!(from, addr, "the answer comes from the drone's own port");
    // Empty, CrazySim's hello and bye, and datagrams too long for CRTP (a full 1500-byte
    // MTU's worth, and one past the 31-byte maximum).
    for g in [&[][..], &[0xF3], &[0xF4], &[0x5C; 1500], &[0x5C; 32]] {
        other.send_to(g, addr).await.expect("garbage");
    }
    sleep(Duration::from_millis(100)).await;
    if let Ok(Ok((n, _))) = timeout(Duration::from_millis(50), other.recv_from(&mut buf)).await {
        panic!("nothing but the probe is answered; got {:?}", &buf[..n]);
    }

    // The Crazyflie never noticed: its stream goes on and params still answer.
    let before = stream.next().await.expect("still streaming").timestamp;
    let until = tokio::time::Instant::now() + Duration::from_millis(300);
    let mut after = before;
    while let Ok(Ok(d)) = tokio::time::timeout_at(until, stream.next()).await {
        after = d.timestamp;
    }
    assert!(
        after >= before + 250,
        "stream went on: {before} → {after} ms"
    );
    let kp: f32 = cf.param.get("pid_rate.roll_kp").await.expect("param");
    assert_eq!(kp, 250.0);

    // A real CRTP request from another client takes over the replies (last peer heard from)
    // — here cflib's link-source query …
    other.send_to(&[0xFD, 0x00], addr).await.expect("source");
    let reply = loop {
        let (n, from) = timeout(Duration::from_secs(1), other.recv_from(&mut buf))
            .await
            .expect("the other client is answered")
            .expect("recv");
        assert_eq!(from, addr);
        if buf[0] == 0xF1 {
            break buf[1..n].to_vec();
        }
    };
    assert!(reply.starts_with(b"Bitcraze Crazyflie"), "{reply:?}");
    // … and the Crazyflie's next request takes them back.
    let kp: f32 = timeout(Duration::from_secs(2), cf.param.get("pid_rate.pitch_kp"))
        .await
        .expect("answered after the takeover")
        .expect("param");
    assert_eq!(kp, 250.0);
    assert!(server.drones[0].0.is_running());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replies_go_to_the_client_whose_request_caused_them() {
    let server = SimServer::start(
        "127.0.0.1",
        0,
        vec![VirtualParams::new("route", [0.0; 3], 0.0)],
    )
    .await
    .expect("serve");
    let addr = server.drones[0].1;
    let (a, _) = local_socket().await;
    let (b, _) = local_socket().await;
    // A bursts 300 numbered echo requests; B asks once right after, before A's echoes are
    // all back (the server paces its replies).
    for i in 0u32..300 {
        let mut d = vec![0xFC];
        d.extend(i.to_le_bytes());
        a.send_to(&d, addr).await.expect("a");
    }
    b.send_to(&[0xFC, b'B', b'B', b'B', b'B'], addr)
        .await
        .expect("b");
    let mut buf = [0u8; 64];
    let mut got_a = Vec::new();
    // (The boot console text also arrives, at whoever spoke first: skip it.)
    while let Ok(Ok((n, _))) = timeout(Duration::from_millis(500), a.recv_from(&mut buf)).await {
        if buf[0] & 0xF3 == 0xF0 {
            assert_eq!(n, 5, "{:?}", &buf[..n]);
            got_a.push(u32::from_le_bytes([buf[1], buf[2], buf[3], buf[4]]));
        }
    }
    let mut got_b = Vec::new();
    while let Ok(Ok((n, _))) = timeout(Duration::from_millis(100), b.recv_from(&mut buf)).await {
        if buf[0] & 0xF3 == 0xF0 {
            got_b.push(buf[..n].to_vec());
        }
    }
    assert_eq!(
        got_a,
        (0..300).collect::<Vec<_>>(),
        "A gets all its echoes, in order"
    );
    assert_eq!(
        got_b,
        [vec![0xF0, b'B', b'B', b'B', b'B']],
        "B gets only its own"
    );
}

/// A burst deeper than the drone's host buffer (1024 replies, drained at 2000 packets/s: half
/// a second) is still draining when B starts: B gets none of A's replies, only its own once
/// A's are out — the route switches where B's marker sits in the queue, however deep (a
/// switch by timeout, 200 ms before, handed B the rest of A's queue).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_new_client_gets_none_of_a_deep_queue_meant_for_an_earlier_one() {
    let server = SimServer::start(
        "127.0.0.1",
        0,
        vec![VirtualParams::new("deep", [0.0; 3], 0.0)],
    )
    .await
    .expect("serve");
    let addr = server.drones[0].1;
    let (a, _) = local_socket().await;
    let (b, _) = local_socket().await;
    for i in 0u32..3000 {
        let mut d = vec![0xFC];
        d.extend(i.to_le_bytes());
        a.send_to(&d, addr).await.expect("a");
        if i % 500 == 499 {
            sleep(Duration::from_millis(5)).await;
        }
    }
    // B asks as a client does: again every 200 ms until answered (the server's socket
    // buffer may drop a datagram while A's burst fills it), then listens on.
    let t_b = tokio::time::Instant::now();
    let mut buf = [0u8; 64];
    let mut got_b = Vec::new();
    let mut first_b = None;
    while t_b.elapsed() < Duration::from_secs(3) {
        if first_b.is_none() {
            b.send_to(&[0xFC, b'B', b'B', b'B', b'B'], addr)
                .await
                .expect("b");
        }
        while let Ok(Ok((n, _))) = timeout(Duration::from_millis(200), b.recv_from(&mut buf)).await
        {
            if buf[0] & 0xF3 == 0xF0 {
                first_b.get_or_insert(t_b.elapsed());
                got_b.push(buf[..n].to_vec());
            }
        }
    }
    let mut got_a = Vec::new();
    while let Ok(Ok((n, _))) = timeout(Duration::from_millis(100), a.recv_from(&mut buf)).await {
        if buf[0] & 0xF3 == 0xF0 && n == 5 {
            got_a.push(u32::from_le_bytes([buf[1], buf[2], buf[3], buf[4]]));
        }
    }
    println!(
        "A got {} of 3000 echoes; B's answer after {first_b:?}",
        got_a.len()
    );
    assert!(!got_b.is_empty(), "B is answered");
    assert!(
        got_b.iter().all(|d| d == &[0xF0, b'B', b'B', b'B', b'B']),
        "B gets only its own: {} echoes of A's among {}",
        got_b.iter().filter(|d| d[1] != b'B').count(),
        got_b.len()
    );
    assert!(
        first_b.is_some_and(|t| t > Duration::from_millis(250)),
        "the queue was deep: B waited behind it ({first_b:?})"
    );
    assert!(got_a.windows(2).all(|w| w[0] < w[1]), "A's in order");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cut_drone_closes_its_socket_so_the_client_notices() {
    let server = SimServer::start(
        "127.0.0.1",
        0,
        vec![VirtualParams::new("cut", [0.0; 3], 0.0)],
    )
    .await
    .expect("serve");
    let (handle, addr) = server.drones[0].clone();
    let conn = UdpConnection::open("127.0.0.1", addr.port())
        .await
        .expect("open");
    conn.send_packet(Packet::from(vec![0xF0, 1]))
        .await
        .expect("echo");
    timeout(Duration::from_secs(1), conn.recv_packet())
        .await
        .expect("answered before the cut")
        .expect("link up");
    handle.cut_link();
    sleep(Duration::from_millis(200)).await;
    // The next datagram draws "port unreachable": the link reports itself lost.
    let _ = conn.send_packet(Packet::from(vec![0xF0, 2])).await;
    let r = timeout(Duration::from_secs(2), async {
        loop {
            if conn.recv_packet().await.is_err() {
                break;
            }
        }
    })
    .await;
    assert!(r.is_ok(), "the client noticed the cut within 2 s");
    match conn.status().await {
        ConnectionStatus::Disconnected(reason) => println!("after the cut: `{reason}`"),
        other => panic!("still {other:?}"),
    }
}

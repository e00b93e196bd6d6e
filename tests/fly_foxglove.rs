//! The live Foxglove view of a real `cfswarm fly --headless --foxglove` run (the binary, three
//! virtual drones, real time): a WebSocket client speaking the Foxglove protocol connects
//! while the swarm flies, gets the server info (no capability a client could act through)
//! and the channel advertisements (the MCAP file's schemas, byte for byte), subscribes to
//! `/scene` and `/cf1/state` and validates every message it gets against the advertised
//! JSON Schema. What the client sends back (a client channel, a publish, a parameter write)
//! changes nothing: the flight still ends `result: ok`.

mod common;

use std::collections::HashMap;
use std::io::BufRead;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc as std_mpsc;
use std::time::Duration;

use cfswarm::record::Kind;
use futures::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

/// Kills the flight if the test fails half-way.
struct Flight(Child);

impl Drop for Flight {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Wait for a stdout line containing `needle` (the whole line).
fn wait_line(lines: &std_mpsc::Receiver<String>, seen: &mut Vec<String>, needle: &str) -> String {
    loop {
        match lines.recv_timeout(Duration::from_secs(60)) {
            Ok(l) => {
                seen.push(l.clone());
                if l.contains(needle) {
                    return l;
                }
            }
            Err(e) => panic!(
                "no `{needle}` line ({e}); stdout so far:\n{}",
                seen.join("\n")
            ),
        }
    }
}

struct Advertised {
    id: u64,
    schema_name: String,
    schema: Value,
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_websocket_client_follows_a_headless_flight_and_every_message_fits_its_schema() {
    let logs = common::temp_dir("fly-foxglove");
    let child = Command::new(env!("CARGO_BIN_EXE_cfswarm"))
        .env(cfswarm::link::toc_cache::ENV, common::toc_cache_dir())
        .args([
            "fly",
            "--headless",
            "--foxglove",
            "127.0.0.1:0",
            "--log-dir",
        ])
        .arg(&logs)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("run cfswarm");
    let mut flight = Flight(child);
    let stdout = flight.0.stdout.take().unwrap();
    let (line_tx, lines) = std_mpsc::channel();
    std::thread::spawn(move || {
        for l in std::io::BufReader::new(stdout).lines() {
            let Ok(l) = l else { break };
            if line_tx.send(l).is_err() {
                break;
            }
        }
    });
    let mut seen = Vec::new();
    // The server says where it bound (port 0: the OS's choice).
    let line = wait_line(&lines, &mut seen, "foxglove serving ws://");
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("ws://"))
        .expect("a ws:// URL")
        .to_string();
    assert!(url.starts_with("ws://127.0.0.1:"), "{line}");
    assert!(!url.ends_with(":0"), "the bound port, not 0: {line}");

    let mut request = url.as_str().into_client_request().unwrap();
    request
        .headers_mut()
        .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, response) = tokio::time::timeout(
        Duration::from_secs(20),
        tokio_tungstenite::connect_async(request),
    )
    .await
    .expect("connect in time")
    .expect("the server accepts a Foxglove client");
    assert_eq!(
        response.headers()["sec-websocket-protocol"],
        "foxglove.sdk.v1"
    );

    let mut server_info = None;
    let mut channels: HashMap<String, Advertised> = HashMap::new();
    let wanted = ["/scene", "/cf1/state"];
    let mut subscribed: HashMap<u32, String> = HashMap::new();
    let mut received: HashMap<String, Vec<Value>> = HashMap::new();
    let mut validators: HashMap<String, jsonschema::Validator> = HashMap::new();
    let mut last_log_time: HashMap<u32, u64> = HashMap::new();
    let enough = 5;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(60);
    while received.len() < wanted.len() || received.values().any(|v| v.len() < enough) {
        let msg = tokio::time::timeout_at(deadline, ws.next())
            .await
            .unwrap_or_else(|_| {
                panic!(
                    "too few messages: {:?} (advertised {:?})",
                    received
                        .iter()
                        .map(|(t, v)| (t, v.len()))
                        .collect::<Vec<_>>(),
                    channels.keys().collect::<Vec<_>>()
                )
            })
            .expect("the server keeps the connection open during the flight")
            .expect("a WebSocket message");
        match msg {
            Message::Text(text) => {
                let v: Value = serde_json::from_str(&text).expect("protocol JSON");
                match v["op"].as_str() {
                    Some("serverInfo") => server_info = Some(v),
                    Some("advertise") => {
                        for ch in v["channels"].as_array().unwrap() {
                            let topic = ch["topic"].as_str().unwrap().to_string();
                            assert_eq!(ch["encoding"], "json", "{ch}");
                            let schema_text = ch["schema"].as_str().unwrap();
                            let schema = if schema_text.is_empty() {
                                Value::Null
                            } else {
                                assert_eq!(ch["schemaEncoding"], "jsonschema", "{ch}");
                                serde_json::from_str(schema_text).expect("schema is JSON")
                            };
                            channels.insert(
                                topic,
                                Advertised {
                                    id: ch["id"].as_u64().unwrap(),
                                    schema_name: ch["schemaName"].as_str().unwrap().into(),
                                    schema,
                                },
                            );
                        }
                        // Subscribe to each wanted topic once it is advertised.
                        let mut subs = Vec::new();
                        for topic in wanted {
                            if let Some(ch) = channels.get(topic)
                                && !subscribed.values().any(|t| t == topic)
                            {
                                let sub_id = subscribed.len() as u32 + 1;
                                subscribed.insert(sub_id, topic.to_string());
                                subs.push(json!({"id": sub_id, "channelId": ch.id}));
                            }
                        }
                        if !subs.is_empty() {
                            let sub = json!({"op": "subscribe", "subscriptions": subs});
                            ws.send(Message::text(sub.to_string())).await.unwrap();
                        }
                    }
                    _ => {}
                }
            }
            Message::Binary(data) => {
                // Message data: opcode 1, subscription id (u32 LE), log time (u64 LE), payload.
                assert!(data.len() > 13, "message too short");
                if data[0] != 1 {
                    continue;
                }
                let sub_id = u32::from_le_bytes(data[1..5].try_into().unwrap());
                let log_time = u64::from_le_bytes(data[5..13].try_into().unwrap());
                let topic = subscribed
                    .get(&sub_id)
                    .unwrap_or_else(|| panic!("data for unknown subscription {sub_id}"))
                    .clone();
                let prev = last_log_time.insert(sub_id, log_time);
                assert!(
                    prev.is_none_or(|p| p <= log_time),
                    "{topic}: log time went back"
                );
                let payload: Value =
                    serde_json::from_slice(&data[13..]).expect("the payload is JSON");
                let validator = validators.entry(topic.clone()).or_insert_with(|| {
                    jsonschema::validator_for(&channels[&topic].schema)
                        .expect("the advertised schema is a valid JSON Schema")
                });
                if let Err(e) = validator.validate(&payload) {
                    panic!("{topic} message does not fit its schema: {e}\n{payload}");
                }
                received.entry(topic).or_default().push(payload);
            }
            _ => {}
        }
    }

    // Server info: nothing a client could command through.
    let info = server_info.expect("serverInfo came first");
    let caps: Vec<&str> = info["capabilities"]
        .as_array()
        .expect("capabilities listed")
        .iter()
        .filter_map(|c| c.as_str())
        .collect();
    for forbidden in [
        "clientPublish",
        "services",
        "parameters",
        "parametersSubscribe",
        "playbackControl",
    ] {
        assert!(!caps.contains(&forbidden), "{forbidden} offered: {info}");
    }
    // The MCAP file's schemas, byte for byte (as JSON values).
    let file_schema = |k: Kind| serde_json::from_slice::<Value>(&k.schema_json()).unwrap();
    assert_eq!(channels["/scene"].schema_name, Kind::Scene.schema_name());
    assert_eq!(channels["/scene"].schema, file_schema(Kind::Scene));
    assert_eq!(
        channels["/cf1/state"].schema_name,
        Kind::State.schema_name()
    );
    assert_eq!(channels["/cf1/state"].schema, file_schema(Kind::State));
    assert_eq!(channels["/events"].schema_name, "foxglove.Log");
    // The scene shows the drones.
    let scene_text = received["/scene"]
        .iter()
        .map(|v| v.to_string())
        .collect::<String>();
    assert!(scene_text.contains("cf1") && scene_text.contains("cf3"));

    // A client trying to talk back: a client channel, a message on it, a parameter write.
    let attempts = [
        json!({"op": "advertise", "channels": [{"id": 1, "topic": "/cf1/cmd",
            "encoding": "json", "schemaName": "x"}]}),
        json!({"op": "setParameters", "parameters": [{"name": "stabilizer.stop", "value": 1}]}),
        json!({"op": "callService", "serviceId": 1, "callId": 1}),
    ];
    for a in attempts {
        ws.send(Message::text(a.to_string())).await.unwrap();
    }
    let mut publish = vec![2u8];
    publish.extend_from_slice(&1u32.to_le_bytes());
    publish.extend_from_slice(br#"{"land":true}"#);
    ws.send(Message::binary(publish)).await.unwrap();

    // Like a Foxglove app, the client keeps reading; the server closes it at the end.
    let reader = tokio::spawn(async move { while let Some(Ok(_)) = ws.next().await {} });

    // The flight goes on to its normal end.
    let result = tokio::task::block_in_place(|| wait_line(&lines, &mut seen, "result:"));
    assert!(
        result.contains("result: ok"),
        "{result}\n{}",
        seen.join("\n")
    );
    let status = tokio::task::block_in_place(|| flight.0.wait()).expect("cfswarm exits");
    assert!(status.success(), "{status}\n{}", seen.join("\n"));
    tokio::time::timeout(Duration::from_secs(10), reader)
        .await
        .expect("the server closed the connection when the flight ended")
        .unwrap();
    let _ = std::fs::remove_dir_all(&logs);
}

#[test]
fn addresses_parse_and_bad_ones_say_why() {
    use cfswarm::record::foxglove_ws::{DEFAULT_ADDR, parse_addr};
    use std::net::SocketAddr;
    assert_eq!(
        parse_addr(DEFAULT_ADDR).unwrap(),
        SocketAddr::from(([127, 0, 0, 1], 8765))
    );
    assert_eq!(
        parse_addr("localhost:0").unwrap(),
        SocketAddr::from(([127, 0, 0, 1], 0))
    );
    assert_eq!(parse_addr("[::1]:9000").unwrap().port(), 9000);
    let e = parse_addr("8765").unwrap_err().to_string();
    assert!(e.contains("\"8765\"") && e.contains("HOST:PORT"), "{e}");
    let e = parse_addr("localhost:http").unwrap_err().to_string();
    assert!(e.contains("port"), "{e}");
}

#[test]
fn a_taken_port_is_an_error_naming_the_address() {
    use cfswarm::record::foxglove_ws::FoxgloveLive;
    let first = FoxgloveLive::start(std::net::SocketAddr::from(([127, 0, 0, 1], 0))).unwrap();
    assert_ne!(first.addr().port(), 0, "the bound port is reported");
    let e = FoxgloveLive::start(first.addr())
        .err()
        .expect("the port is taken");
    assert!(e.to_string().contains(&first.addr().to_string()), "{e}");
}

/// A `--no-record` flight watched live: a live-only recorder (no file) feeds the server, a
/// Foxglove client subscribes and gets the record's exact JSON with its run-clock log time.
#[test]
fn a_live_only_recorder_serves_records_to_a_subscribed_client() {
    use cfswarm::record::foxglove_ws::FoxgloveLive;
    use cfswarm::record::types::ConsoleLine;
    use cfswarm::record::{Record, RecordConfig, Recorder};

    let live = FoxgloveLive::start(std::net::SocketAddr::from(([127, 0, 0, 1], 0))).unwrap();
    let url = live.url();
    let rec = Recorder::live_only(&RecordConfig::default()).unwrap();
    assert!(rec.path().as_os_str().is_empty(), "no file");
    rec.add_live(Box::new(live));
    let line = |n: u64| Record::Console {
        drone: "cf1".into(),
        msg: ConsoleLine {
            text: format!("line {n}"),
            ..Default::default()
        },
    };
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let (payload, log_time) = runtime.block_on(async {
        let mut req = url.as_str().into_client_request().unwrap();
        req.headers_mut()
            .insert("sec-websocket-protocol", "foxglove.sdk.v1".parse().unwrap());
        let (mut ws, _) = tokio_tungstenite::connect_async(req).await.unwrap();
        let mut n = 0;
        let mut channel = None;
        loop {
            // Log until the channel is advertised and a message reaches the client.
            n += 1;
            assert!(n < 200, "nothing came in 40 s");
            assert!(rec.log(n * 1_000, line(n)));
            let next = tokio::time::timeout(Duration::from_millis(200), ws.next()).await;
            let Ok(Some(Ok(msg))) = next else {
                continue;
            };
            match msg {
                Message::Text(t) => {
                    let v: Value = serde_json::from_str(&t).unwrap();
                    if v["op"] == "advertise" {
                        let ch = &v["channels"][0];
                        assert_eq!(ch["topic"], "/cf1/console");
                        assert_eq!(ch["schemaName"], Kind::Console.schema_name());
                        channel = ch["id"].as_u64();
                        let sub = json!({"op": "subscribe",
                            "subscriptions": [{"id": 7, "channelId": channel}]});
                        ws.send(Message::text(sub.to_string())).await.unwrap();
                    }
                }
                Message::Binary(b) if b[0] == 1 => {
                    assert!(channel.is_some(), "data before the advertisement");
                    assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 7);
                    let t = u64::from_le_bytes(b[5..13].try_into().unwrap());
                    break (b[13..].to_vec(), t);
                }
                _ => {}
            }
        }
    });
    // Byte for byte the record's JSON, at its run-clock log time.
    assert_eq!(log_time % 1_000, 0);
    assert_eq!(payload, line(log_time / 1_000).to_json().unwrap());
    let report = rec.finish().unwrap();
    assert_eq!(report.messages, 0, "a live-only recorder writes no file");
}

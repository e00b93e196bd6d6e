//! Link statistics per radio: the drones that share a Crazyradio (real or virtual, see
//! [`crate::link::budget::RadioKey`]) summed into one record, `/radioN/link` (virtual radio N)
//! or `/dongleN/link` (Crazyradio N), and one line on the console. Rates add up over the
//! radio's drones; the ack ratio and retries are weighted by each drone's transactions; the
//! latency is the mean of the drones' echo round trips.

use std::collections::BTreeMap;

use crate::link::budget::RadioKey;
use crate::record::foxglove::Time;
use crate::record::types::LinkStats;

use super::fleet::DroneSlot;

/// One radio's figures now.
#[derive(Clone, Debug, PartialEq)]
pub struct RadioView {
    pub radio: RadioKey,
    pub drones: usize,
    pub tx_per_s: f64,
    pub ack_rate: Option<f64>,
    pub retries: Option<f64>,
    pub latency_ms: Option<f64>,
    pub up_pps: f64,
    pub down_pps: f64,
}

impl RadioView {
    /// `radio0 3 drones 998 tx/s ack 97 % 0.12 retries 4.1 ms`
    pub fn line(&self) -> String {
        let mut s = format!("{} {} tx/s", self.radio.tag(), self.tx_per_s.round());
        if let Some(a) = self.ack_rate {
            s.push_str(&format!(" ack {:.0}%", 100.0 * a));
        }
        if let Some(r) = self.retries {
            s.push_str(&format!(" retr {r:.2}"));
        }
        if let Some(l) = self.latency_ms {
            s.push_str(&format!(" {l:.1}ms"));
        }
        s
    }
}

/// The radios of the connected drones.
pub fn views(slots: &[DroneSlot]) -> Vec<RadioView> {
    let mut by: BTreeMap<RadioKey, Vec<&DroneSlot>> = BTreeMap::new();
    for s in slots.iter().filter(|s| s.link.is_some()) {
        if let Some(k) = RadioKey::of(&s.cfg.uri) {
            by.entry(k).or_default().push(s);
        }
    }
    by.into_iter()
        .map(|(radio, ds)| {
            let stats: Vec<_> = ds.iter().filter_map(|d| d.radio.as_ref()).collect();
            let tx: f64 = stats.iter().map(|r| r.radio_send_rate as f64).sum();
            let weighted =
                |f: &dyn Fn(&crazyflie_lib::crazyflie_link::RadioLinkStatistics) -> f64| {
                    (tx > 0.0).then(|| {
                        stats
                            .iter()
                            .map(|r| f(r) * r.radio_send_rate as f64)
                            .sum::<f64>()
                            / tx
                    })
                };
            let lat: Vec<f64> = ds.iter().filter_map(|d| d.latency_ms()).collect();
            RadioView {
                radio,
                drones: ds.len(),
                tx_per_s: tx,
                ack_rate: weighted(&|r| r.link_quality as f64),
                retries: weighted(&|r| r.avg_retries as f64),
                latency_ms: (!lat.is_empty()).then(|| lat.iter().sum::<f64>() / lat.len() as f64),
                up_pps: ds.iter().map(|d| d.pps.0).sum(),
                down_pps: ds.iter().map(|d| d.pps.1).sum(),
            }
        })
        .collect()
}

/// The per-radio records at `t_ns`: (topic prefix, message).
pub fn records(slots: &[DroneSlot], t_ns: u64) -> Vec<(String, LinkStats)> {
    views(slots)
        .into_iter()
        .map(|v| {
            (
                v.radio.tag(),
                LinkStats {
                    timestamp: Time::from_ns(t_ns),
                    ack_rate: v.ack_rate.unwrap_or(f64::NAN),
                    latency_ms: v.latency_ms,
                    up_pps: v.up_pps,
                    down_pps: v.down_pps,
                    radio_ack_rate: v.ack_rate,
                    radio_retries: v.retries,
                    radio_tx_per_s: Some(v.tx_per_s),
                    radio: Some(v.radio.tag()),
                    ..Default::default()
                },
            )
        })
        .collect()
}

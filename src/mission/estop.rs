//! STOP ALL on the wire: every drone's emergency stop is sent from its own task, at once and
//! repeatedly, so one lost packet, one slow link or one hung drone never delays or loses the
//! stop for the others, and the mission loop and the screen never wait for it.
//!
//! Per drone: [`STOP_REPEATS`] rounds, [`STOP_SPACING_MS`] apart, each an emergency stop
//! (supervisor port 9, channel 1, `[0x03]`: motors off, supervisor → Locked until reboot;
//! firmware `src/modules/src/crtp_supervisor.c`, `supervisor.c`; crazyflie-lib 0.8.2
//! `Supervisor::send_emergency_stop`) followed by a stop setpoint (commander, which also cuts
//! thrust on firmware that missed the stop; `crtp_commander_generic.c`, type 0). An emergency
//! stop gets no reply, so repeating is the only defence against loss: with independent loss
//! p per packet, all 15 lost has probability p^15 (p = 0.2: 3·10⁻¹¹). Crazyswarm2 likewise
//! sends its unacknowledged broadcasts 15 times (issue 11). 15 rounds 4 ms apart take 56 ms,
//! inside the 100 ms a STOP ALL must take to reach every motor.
//!
//! Radio broadcast: a Crazyradio can send one unacknowledged packet to every drone on a
//! channel (crazyradio 0.7 `set_ack_enable(false)`, Crazyswarm's broadcast address), but
//! crazyflie-link 0.5.1 owns the dongle behind its shared radio thread and exposes no
//! broadcast through `ConnectionTrait`; so `radio://` drones get the same per-link repeats.
//! A broadcast would be added here once the link crate offers it.

use std::sync::Arc;
use std::time::Duration;

use crazyflie_lib::Crazyflie;
use tokio::task::JoinHandle;

/// Rounds of (emergency stop, stop setpoint) per drone.
pub const STOP_REPEATS: usize = 15;
/// Spacing of the rounds, ms.
pub const STOP_SPACING_MS: u64 = 4;

/// Start stopping every drone in `links`, each on its own task; returns the tasks (awaiting
/// them is optional: they end after `STOP_REPEATS` rounds, or at once when a link is gone).
pub fn stop_every_drone(links: Vec<Arc<Crazyflie>>) -> Vec<JoinHandle<()>> {
    links
        .into_iter()
        .map(|cf| {
            tokio::spawn(async move {
                for k in 0..STOP_REPEATS {
                    let stop = cf.supervisor.send_emergency_stop().await;
                    let _ = cf.commander.setpoint_stop().await;
                    if stop.is_err() {
                        return; // the link is gone: nothing more can be sent
                    }
                    if k + 1 < STOP_REPEATS {
                        tokio::time::sleep(Duration::from_millis(STOP_SPACING_MS)).await;
                    }
                }
            })
        })
        .collect()
}

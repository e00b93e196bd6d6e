//! Links: every way of reaching a Crazyflie ends in a `crazyflie_lib::Crazyflie`.
//! - `sim://` — an in-process virtual Crazyflie behind our own `ConnectionTrait` ([`sim`]);
//! - `udp://host:port` — one CRTP packet per datagram, as cflib ≥ 0.1.32 and CrazySim use;
//! - `radio://…`, `usb://…` — real hardware through crazyflie-link's `LinkContext`.

pub mod sim;

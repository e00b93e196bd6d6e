#!/usr/bin/env python3
"""Bitcraze's own Python cflib against `cfswarm sim` (run by tests/link_cflib.rs).

Usage: cflib_sim.py URI [--scan]

Through cflib's UDP driver (cflib >= 0.1.32):
  - with --scan: `cflib.crtp.scan_interfaces()` lists URI (cflib probes 19850..19859 with a
    lone 0xFF datagram, so URI's port must be in that range);
  - `SyncCrazyflie(URI)` connects (link source, protocol version, log reset, both TOCs,
    memory) and then reads every parameter once (`fully_connected`);
  - reads a firmware default (`pid_rate.roll_kp` = 250), writes the Kalman origin and
    resets the estimator, and reads the written value back from the firmware;
  - streams `stateEstimate.x/y/z` at 100 Hz through `SyncLogger` and checks the rate and
    that the estimate sits at the origin it was given.
Prints one `figures: {json}` line. Exit status: 0 all good, 1 a check failed (printed),
2 usage, 3 cflib is missing.
"""

import importlib.metadata
import json
import signal
import sys
import threading
import time

try:
    import cflib.crtp
    from cflib.crazyflie import Crazyflie
    from cflib.crazyflie.log import LogConfig
    from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
    from cflib.crazyflie.syncLogger import SyncLogger
except ImportError as e:  # pragma: no cover - exercised when the package is absent
    print(f"missing Python package ({e}); install with: pip install cflib", file=sys.stderr)
    sys.exit(3)

ORIGIN = (0.7, -0.3)
TIMEOUT_S = 20.0


class CheckFailed(Exception):
    pass


def check(ok, what):
    if not ok:
        raise CheckFailed(what)


def scan(uri):
    t0 = time.monotonic()
    found = [entry[0] for entry in cflib.crtp.scan_interfaces()]
    figures = {"scan_s": round(time.monotonic() - t0, 3), "scan_found": found}
    check(uri in found, f"scan did not find {uri}: {found}")
    return figures


def read_back(cf, name):
    """Ask the firmware for `name` again and return the value it reports."""
    got = threading.Event()
    value = {}

    def updated(complete_name, v):
        value["v"] = v
        got.set()

    group, short = name.split(".")
    cf.param.add_update_callback(group=group, name=short, cb=updated)
    cf.param.request_param_update(name)
    check(got.wait(TIMEOUT_S), f"no value update for {name}")
    cf.param.remove_update_callback(group=group, name=short, cb=updated)
    return float(value["v"])


def fly(uri):
    figures = {}
    t0 = time.monotonic()
    cf = Crazyflie(rw_cache=None)
    with SyncCrazyflie(uri, cf=cf) as scf:
        figures["connect_s"] = round(time.monotonic() - t0, 3)
        figures["protocol_version"] = cf.platform.get_protocol_version()
        check(figures["protocol_version"] == 12, f"protocol version {figures['protocol_version']}")
        figures["log_toc"] = sum(len(g) for g in cf.log.toc.toc.values())
        figures["param_toc"] = sum(len(g) for g in cf.param.toc.toc.values())
        check(figures["log_toc"] > 50 and figures["param_toc"] > 50, "TOCs too small")

        waiter = threading.Thread(target=scf.wait_for_params, daemon=True)
        waiter.start()
        waiter.join(TIMEOUT_S)
        check(scf.is_params_updated(), "cflib never read every parameter (fully_connected)")
        figures["all_params_s"] = round(time.monotonic() - t0, 3)

        roll_kp = float(cf.param.get_value("pid_rate.roll_kp"))
        check(roll_kp == 250.0, f"pid_rate.roll_kp = {roll_kp}, expected the firmware's 250")

        cf.param.set_value("kalman.initialX", ORIGIN[0])
        cf.param.set_value("kalman.initialY", ORIGIN[1])
        cf.param.set_value("kalman.resetEstimation", 1)
        x0 = read_back(cf, "kalman.initialX")
        check(abs(x0 - ORIGIN[0]) < 1e-6, f"kalman.initialX reads back {x0}")
        figures["initialX_read_back"] = x0
        time.sleep(0.2)

        lc = LogConfig(name="estimate", period_in_ms=10)
        for v in ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z"):
            lc.add_variable(v, "float")
        samples = []
        with SyncLogger(scf, lc) as logger:
            t_log = None
            for timestamp, data, _ in logger:
                if t_log is None:
                    t_log = time.monotonic()
                    first_ts = timestamp
                    continue
                samples.append((timestamp, data))
                if len(samples) >= 200:
                    break
            wall_s = time.monotonic() - t_log
        figures["log_rate_hz"] = round(len(samples) / wall_s, 1)
        figures["log_rate_fw_hz"] = round(
            1000.0 * len(samples) / (samples[-1][0] - first_ts), 1
        )
        check(
            abs(figures["log_rate_hz"] - 100.0) < 10.0,
            f"stateEstimate at {figures['log_rate_hz']} Hz, expected 100",
        )
        check(figures["log_rate_fw_hz"] == 100.0, f"firmware clock {figures['log_rate_fw_hz']} Hz")
        last = samples[-1][1]
        figures["estimate_m"] = [round(last[f"stateEstimate.{a}"], 4) for a in "xyz"]
        for _, d in samples:
            x, y, z = (d[f"stateEstimate.{a}"] for a in "xyz")
            check(
                abs(x - ORIGIN[0]) < 0.02 and abs(y - ORIGIN[1]) < 0.02 and abs(z) < 0.05,
                f"estimate ({x:.3f}, {y:.3f}, {z:.3f}) is not at the origin {ORIGIN}",
            )
    figures["session_s"] = round(time.monotonic() - t0, 3)
    return figures


def main(argv):
    if len(argv) < 2 or argv[1].startswith("-"):
        print(__doc__, file=sys.stderr)
        return 2
    uri = argv[1]
    # Never hang the test: cflib waits on events without timeouts in places.
    signal.signal(signal.SIGALRM, lambda *_: (print("FAIL: timed out", flush=True), sys.exit(1)))
    signal.alarm(int(3 * TIMEOUT_S))
    cflib.crtp.init_drivers()
    figures = {"cflib": importlib.metadata.version("cflib")}
    try:
        if "--scan" in argv[2:]:
            figures.update(scan(uri))
        figures.update(fly(uri))
    except CheckFailed as e:
        print(f"FAIL: {e}", flush=True)
        print("figures: " + json.dumps(figures), flush=True)
        return 1
    print("figures: " + json.dumps(figures), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

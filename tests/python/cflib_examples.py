#!/usr/bin/env python3
"""Bitcraze's cflib examples, as calls, against `cfswarm sim` (run by tests/link_cflib.rs).

Usage: cflib_examples.py SCENARIO URI [URI...]

The pip packages of cflib (wheel and sdist of 0.1.34) ship no examples and we may not commit
Bitcraze's files, so each scenario below is OUR OWN script making exactly the cflib API calls
of the named Bitcraze example (crazyflie-lib-python `examples/` and `sys_test/`), in the same
order, with the URI changed; the trajectory is our own polynomial, not Bitcraze's figure 8.
Each also checks what the drone did. Prints one `figures: {json}` line; exit status 0 all
good, 1 a check failed (printed), 2 usage, 3 cflib is missing.

Scenarios:
  names       every parameter and log variable cfclient's tabs and cflib's examples use
              (listed below with where each comes from) is in the TOCs, with no KeyError on
              cfclient's unguarded `param.values[group][name]` reads; a PID gain written
              through cflib sticks: read back after a reconnect.
  motion      examples/step-by-step/sbs_motion_commander.py and
              autonomy/motion_commander_demo.py: deck check by param callback,
              MotionCommander take-off, forward/back/turn, land.
  trajectory  autonomy/autonomous_sequence_high_level.py: get_mems(TYPE_TRAJ)[0], Poly4D
              upload with write_data_sync, define_trajectory, reset_estimator, arming,
              takeoff, start_trajectory(relative_position=True), land, stop.
  swarm       step-by-step/sbs_swarm.py: Swarm + CachedCfFactory, light_check (led.bitmask),
              reset_estimators, arm, take_off, run_sequence (go_to), land.
  logging     logging/basiclog.py and basiclog_sync.py: LogConfig with 7 variables
              (pm.vbat fetched as FP16), async callbacks, SyncLogger.
  params      parameters/basicparam.py: update callbacks for every group, cpu.flash,
              get_value / set_value pid_attitude.pitch_kd.
  persistent  parameters/persistent_params.py: persistent_get_state of every persistent
              parameter, set ring.effect, persistent_store, state, persistent_clear, and
              the stored value survives a reconnect.
  link        sys_test/single_cf_grounded/test_link.py (latency and 1000-packet bandwidth
              echo bursts, raw link driver) and test_power_switch.py (PowerSwitch STM32 off:
              echo unanswered; on: answered).
"""

import json
import math
import struct
import sys
import threading
import time

try:
    import cflib.crtp
    from cflib.crazyflie import Crazyflie
    from cflib.crazyflie.log import LogConfig
    from cflib.crazyflie.mem import MemoryElement, Poly4D
    from cflib.crazyflie.swarm import CachedCfFactory, Swarm
    from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
    from cflib.crazyflie.syncLogger import SyncLogger
    from cflib.crtp.crtpstack import CRTPPacket, CRTPPort
    from cflib.positioning.motion_commander import MotionCommander
    from cflib.utils.power_switch import PowerSwitch
    from cflib.utils.reset_estimator import reset_estimator
except ImportError as e:  # pragma: no cover - exercised when the package is absent
    print(f"missing Python package ({e}); install with: pip install cflib", file=sys.stderr)
    sys.exit(3)

TIMEOUT_S = 20.0

# Parameters read or written by name, and where. cfclient = crazyflie-clients-python
# src/cfclient; cflib = crazyflie-lib-python.
PARAMS = {
    "deck.bcZRanger": "cfclient ui/tabs/FlightTab.py (param.values, unguarded)",
    "deck.bcZRanger2": "cfclient FlightTab.py",
    "deck.bcFlow": "cfclient FlightTab.py",
    "deck.bcFlow2": "cfclient FlightTab.py; cflib sbs_motion_commander.py",
    "deck.bcLighthouse4": "cfclient FlightTab.py, lighthouse_tab.py",
    "deck.bcLoco": "cfclient FlightTab.py, locopositioning_tab.py",
    "deck.bcDWM1000": "cfclient FlightTab.py",
    "deck.bcLedRing": "cfclient LEDRingTab.py",
    "deck.bcColorLedBot": "cfclient ColorLEDTab.py",
    "deck.bcColorLedTop": "cfclient ColorLEDTab.py",
    "deck.bcMultiranger": "cflib examples/multiranger",
    "deck.bcAI": "cflib examples/aideck",
    "deck.bcBuzzer": "firmware deck list (cfclient Parameters tab)",
    "deck.bcUSD": "cflib examples/usdcard",
    "deck.bcGTGPS": "cfclient GpsTab.py",
    "deck.bcCPPM": "firmware deck list",
    "flightmode.althold": "cfclient FlightTab.py, headless.py",
    "flightmode.poshold": "cfclient FlightTab.py",
    "flightmode.posSet": "cfclient FlightTab.py",
    "system.taskDump": "cfclient ConsoleTab.py",
    "system.storageStats": "cfclient ConsoleTab.py",
    "system.assertInfo": "cfclient ConsoleTab.py",
    "health.startPropTest": "cfclient ConsoleTab.py",
    "health.startBatTest": "cfclient ConsoleTab.py",
    "firmware.revision0": "cfclient dialogs/about.py",
    "firmware.revision1": "cfclient dialogs/about.py",
    "firmware.modified": "cfclient dialogs/about.py",
    "imu_sensors.BMP3XX": "cfclient about.py, FlightTab.py (imu_sensors group callback)",
    "led.bitmask": "cflib sbs_swarm.py",
    "ring.effect": "cfclient LEDRingTab.py; cflib persistent_params.py",
    "ring.headlightEnable": "cfclient LEDRingTab.py",
    "sound.effect": "cfclient widgets/geo_estimator_widget.py",
    "led_deck_ctrl.rgb888": "cfclient geo_estimator_widget.py",
    "colorLedBot.wrgb8888": "cfclient ColorLEDTab.py",
    "colorLedTop.wrgb8888": "cfclient ColorLEDTab.py",
    "commander.enHighLevel": "cfclient FlightTab.py",
    "kalman.resetEstimation": "cflib utils/reset_estimator.py",
    "kalman.initialX": "cflib examples (initial position)",
    "stabilizer.controller": "cflib autonomous_sequence_high_level.py",
    "stabilizer.estimator": "cflib examples/lighthouse",
    "cpu.flash": "cflib basicparam.py",
    "pid_attitude.pitch_kd": "cflib basicparam.py",
    "pid_rate.roll_kp": "cfclient TuningTab.py",
    "pid_rate.pitch_kp": "cfclient TuningTab.py",
    "pid_attitude.roll_kp": "cfclient TuningTab.py",
    "posCtlPid.xKp": "cfclient TuningTab.py",
    "posCtlPid.zKp": "cfclient TuningTab.py",
    "velCtlPid.vxKp": "cfclient TuningTab.py",
    "velCtlPid.vxKFF": "cfclient TuningTab.py",
    "lighthouse.bsCalibReset": "cfclient lighthouse_tab.py",
    "pm.lowVoltage": "firmware pm (cfclient Parameters tab)",
}

LOGS = {
    "stateEstimate.x": "cfclient pose_logger.py; cflib basiclog.py",
    "stateEstimate.y": "cfclient pose_logger.py",
    "stateEstimate.z": "cfclient pose_logger.py",
    "stateEstimate.roll": "cfclient pose_logger.py",
    "stateEstimate.pitch": "cfclient pose_logger.py",
    "stateEstimate.yaw": "cfclient pose_logger.py",
    "stateEstimate.vx": "cfclient FlightTab.py",
    "stateEstimateZ.z": "cfswarm console",
    "stabilizer.roll": "cflib basiclog.py",
    "stabilizer.pitch": "cflib basiclog.py",
    "stabilizer.yaw": "cflib basiclog.py",
    "stabilizer.thrust": "cfclient FlightTab.py",
    "motor.m1": "cfclient FlightTab.py (uint16_t)",
    "motor.m4": "cfclient FlightTab.py",
    "sys.canfly": "cfclient FlightTab.py",
    "supervisor.info": "cfclient FlightTab.py",
    "pm.vbat": "cfclient ui/main.py; cflib basiclog.py",
    "pm.state": "cfclient ui/main.py",
    "kalman.varPX": "cflib utils/reset_estimator.py",
    "kalman.varPY": "cflib utils/reset_estimator.py",
    "kalman.varPZ": "cflib utils/reset_estimator.py",
    "kalman.stateX": "cfclient configs/log",
    "range.zrange": "cflib examples (flow deck)",
    "range.front": "cflib utils/multiranger.py",
    "motion.deltaX": "cflib examples (flow deck)",
    "acc.x": "cfclient Plotter configs",
    "gyro.x": "cfclient configs/log",
    "baro.asl": "cfclient configs/log",
    "controller.roll": "cfclient configs/log PID tuning",
    "controller.rollRate": "cfclient configs/log",
    "ctrltarget.x": "cfclient configs/log",
    "posCtl.targetX": "cfclient configs/log",
    "health.motorPass": "cfclient ConsoleTab.py (propeller test result)",
    "radio.rssi": "cfclient configs/log",
    "gps.lat": None,  # cfclient GpsTab: the GPS deck driver is off in a default build
}


class CheckFailed(Exception):
    pass


def check(ok, what):
    if not ok:
        raise CheckFailed(what)


def connected(uri, cache=None):
    return SyncCrazyflie(uri, cf=Crazyflie(rw_cache=cache))


def log_positions(scf, seconds, period_ms=50):
    """stateEstimate x/y/z samples for `seconds` (a SyncLogger in a thread)."""
    conf = LogConfig(name="pos", period_in_ms=period_ms)
    for v in ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z"):
        conf.add_variable(v, "float")
    samples = []
    stop = threading.Event()

    def run():
        with SyncLogger(scf, conf) as logger:
            for entry in logger:
                d = entry[1]
                samples.append((d["stateEstimate.x"], d["stateEstimate.y"], d["stateEstimate.z"]))
                if stop.is_set():
                    break

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return samples, stop, t


def scenario_names(uris):
    figures = {}
    with connected(uris[0]) as scf:
        cf = scf.cf
        ptoc, ltoc = cf.param.toc.toc, cf.log.toc.toc
        figures["params"] = sum(len(g) for g in ptoc.values())
        figures["logs"] = sum(len(g) for g in ltoc.values())
        missing_p = [n for n in PARAMS if n.split(".")[1] not in ptoc.get(n.split(".")[0], {})]
        missing_l = [n for n, src in LOGS.items()
                     if src is not None and n.split(".")[1] not in ltoc.get(n.split(".")[0], {})]
        check(not missing_p, f"parameters missing: {missing_p}")
        check(not missing_l, f"log variables missing: {missing_l}")
        # cfclient reads these as param.values[group][name] after all_updated: no KeyError.
        t0 = time.monotonic()
        scf.wait_for_params()
        figures["all_params_s"] = round(time.monotonic() - t0, 3)
        for n in PARAMS:
            g, s = n.split(".")
            int(float(cf.param.values[g][s]))
        check(int(cf.param.values["deck"]["bcFlow2"]) == 1, "deck.bcFlow2 should be 1")
        check(int(cf.param.values["deck"]["bcZRanger2"]) == 0, "no Z-ranger v2 deck")
        check(ltoc["motor"]["m1"].ctype == "uint16_t", "motor.m1 is uint16_t")
        # A log block of names from the list streams.
        conf = LogConfig(name="names", period_in_ms=20)
        for v in ("motor.m1", "sys.canfly", "supervisor.info", "pm.vbat", "baro.asl"):
            conf.add_variable(v)
        with SyncLogger(scf, conf) as logger:
            for _ in range(3):
                next(logger)
        # A PID gain written through cflib.
        cf.param.set_value("pid_rate.roll_kp", 215.5)
        time.sleep(0.3)
    with connected(uris[0]) as scf:
        got = float(scf.cf.param.get_value("pid_rate.roll_kp"))
        figures["roll_kp_after_reconnect"] = got
        check(abs(got - 215.5) < 1e-3, f"pid_rate.roll_kp did not stick: {got}")
        scf.cf.param.set_value("pid_rate.roll_kp", 250.0)
    return figures


def scenario_motion(uris):
    figures = {}
    deck = threading.Event()
    with connected(uris[0]) as scf:
        def param_deck_flow(_, value_str):
            if int(value_str):
                deck.set()
        scf.cf.param.add_update_callback(group="deck", name="bcFlow2", cb=param_deck_flow)
        time.sleep(1)
        check(deck.wait(5), "Flow deck not reported")
        samples, stop, t = log_positions(scf, 0)
        with MotionCommander(scf, default_height=0.4) as mc:
            time.sleep(1.5)
            mc.forward(0.4)
            mc.turn_left(90)
            mc.back(0.2)
            mc.stop()
        stop.set()
        t.join(5)
    xs = [s[0] for s in samples]
    zs = [s[2] for s in samples]
    check(samples, "no position samples")
    figures["max_z"] = max(zs)
    figures["max_x"] = max(xs)
    figures["final_z"] = zs[-1]
    check(0.3 < max(zs) < 0.6, f"did not hover near 0.4 m: {max(zs)}")
    check(max(xs) > 0.3, f"did not move forward: {max(xs)}")
    return figures


def smooth_piece(duration, start, end):
    """Our own poly4d piece: each axis a cubic smoothstep from start to end (7 coefficients
    beyond c0..c3 zero), yaw 0."""
    polys = []
    for a, b in zip(start, end):
        d = b - a
        polys.append(Poly4D.Poly([a, 0.0, 3 * d / duration**2, -2 * d / duration**3, 0, 0, 0, 0]))
    return Poly4D(duration, polys[0], polys[1], polys[2], Poly4D.Poly([0.0] * 8))


def scenario_trajectory(uris):
    figures = {}
    pieces = [
        smooth_piece(2.0, (0, 0, 0), (0.6, 0, 0)),
        smooth_piece(2.0, (0.6, 0, 0), (0.6, 0.6, 0.2)),
        smooth_piece(2.0, (0.6, 0.6, 0.2), (0, 0, 0)),
    ]
    with connected(uris[0], cache="./cache-traj") as scf:
        cf = scf.cf
        trajectory_mem = cf.mem.get_mems(MemoryElement.TYPE_TRAJ)[0]
        trajectory_mem.trajectory = []
        total = 0.0
        for p in pieces:
            trajectory_mem.trajectory.append(p)
            total += p.duration
        check(trajectory_mem.write_data_sync(), "upload failed")
        cf.high_level_commander.define_trajectory(1, 0, len(trajectory_mem.trajectory))
        reset_estimator(cf)
        samples, stop, t = log_positions(scf, 0)
        commander = cf.high_level_commander
        cf.supervisor.send_arming_request(True)
        time.sleep(1.0)
        commander.takeoff(0.5, 2.0)
        time.sleep(2.5)
        n_before = len(samples)
        commander.start_trajectory(1, 1.0, relative_position=True)
        time.sleep(total)
        n_after = len(samples)
        commander.land(0.0, 2.0)
        time.sleep(2.5)
        commander.stop()
        stop.set()
        t.join(5)
    during = samples[n_before:n_after]
    check(during, "no samples during the trajectory")
    figures["duration_s"] = total
    figures["max_x"] = max(s[0] for s in during)
    figures["max_y"] = max(s[1] for s in during)
    figures["max_z"] = max(s[2] for s in during)
    figures["final_z"] = samples[-1][2]
    # Relative to the take-off point (origin): 0.6 m along x, then 0.6 m along y, up 0.2 m.
    check(0.45 < figures["max_x"] < 0.75, f"x reach {figures['max_x']}")
    check(0.45 < figures["max_y"] < 0.75, f"y reach {figures['max_y']}")
    check(0.6 < figures["max_z"] < 0.8, f"z reach {figures['max_z']}")
    check(figures["final_z"] < 0.1, f"did not land: {figures['final_z']}")
    return figures


def scenario_swarm(uris):
    figures = {"drones": len(uris)}
    heights = {}

    def light_check(scf):
        scf.cf.param.set_value("led.bitmask", 255)
        time.sleep(0.2)
        scf.cf.param.set_value("led.bitmask", 0)

    def arm(scf):
        scf.cf.supervisor.send_arming_request(True)
        time.sleep(0.5)

    def take_off(scf):
        scf.cf.high_level_commander.takeoff(0.6, 2.0)
        time.sleep(2.5)

    def run_sequence(scf, dx):
        cmd = scf.cf.high_level_commander
        cmd.go_to(dx, 0.0, 0.0, 0.0, 1.5, relative=True)
        time.sleep(2.0)

    def land(scf):
        scf.cf.high_level_commander.land(0.0, 2.0)
        time.sleep(2.5)
        scf.cf.high_level_commander.stop()

    factory = CachedCfFactory(rw_cache="./cache-swarm")
    with Swarm(uris, factory=factory) as swarm:
        swarm.parallel_safe(light_check)
        swarm.reset_estimators()
        swarm.parallel_safe(arm)
        swarm.parallel_safe(take_off)
        for uri, pos in swarm.get_estimated_positions().items():
            heights[uri] = pos.z
        swarm.parallel_safe(run_sequence, args_dict={u: [0.3] for u in uris})
        moved = swarm.get_estimated_positions()
        swarm.parallel_safe(land)
        landed = swarm.get_estimated_positions()
    figures["heights"] = heights
    for u in uris:
        check(0.45 < heights[u] < 0.75, f"{u} did not take off: {heights[u]}")
        check(moved[u].x > 0.2, f"{u} did not go_to: {moved[u].x}")
        check(landed[u].z < 0.1, f"{u} did not land: {landed[u].z}")
    return figures


def scenario_logging(uris):
    figures = {}
    rows = []
    done = threading.Event()
    cf = Crazyflie(rw_cache=None)
    cf.connected.add_callback(lambda uri: None)
    ok = threading.Event()
    cf.fully_connected.add_callback(lambda uri: ok.set())
    cf.open_link(uris[0])
    check(ok.wait(TIMEOUT_S), "no connection")
    lg = LogConfig(name="Stabilizer", period_in_ms=100)
    for v in ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z",
              "stabilizer.roll", "stabilizer.pitch", "stabilizer.yaw"):
        lg.add_variable(v, "float")
    lg.add_variable("pm.vbat", "FP16")
    cf.log.add_config(lg)

    def data(ts, d, conf):
        rows.append(d)
        if len(rows) >= 10:
            done.set()
    lg.data_received_cb.add_callback(data)
    lg.start()
    check(done.wait(5), f"only {len(rows)} log packets")
    lg.stop()
    cf.close_link()
    figures["async_rows"] = len(rows)
    check(3.0 < rows[-1]["pm.vbat"] < 4.3, f"vbat {rows[-1]['pm.vbat']}")
    with connected(uris[0]) as scf:
        conf = LogConfig(name="Stabilizer", period_in_ms=10)
        conf.add_variable("stabilizer.roll", "float")
        conf.add_variable("stabilizer.pitch", "float")
        conf.add_variable("stabilizer.yaw", "float")
        n = 0
        t0 = time.monotonic()
        with SyncLogger(scf, conf) as logger:
            for _ in logger:
                n += 1
                if n >= 100:
                    break
        figures["sync_rate_hz"] = round(n / (time.monotonic() - t0), 1)
    check(figures["sync_rate_hz"] > 60, f"rate {figures['sync_rate_hz']}")
    return figures


def scenario_params(uris):
    figures = {}
    cf = Crazyflie(rw_cache=None)
    left = set()
    flash = {}
    full = threading.Event()
    kd = {}
    kd_set = threading.Event()

    def on_connected(uri):
        for group, params in cf.param.toc.toc.items():
            for name in params:
                left.add(f"{group}.{name}")
            cf.param.add_update_callback(group=group, name=None, cb=lambda n, v: left.discard(n))
        cf.param.add_update_callback(group="cpu", name="flash",
                                     cb=lambda n, v: flash.setdefault("v", v))

    cf.connected.add_callback(on_connected)
    cf.fully_connected.add_callback(lambda uri: full.set())
    cf.open_link(uris[0])
    check(full.wait(TIMEOUT_S), "not fully connected")
    figures["pitch_kd_before"] = float(cf.param.get_value("pid_attitude.pitch_kd"))

    def on_kd(name, value):
        kd["v"] = float(value)
        kd_set.set()
    cf.param.add_update_callback(group="pid_attitude", name="pitch_kd", cb=on_kd)
    cf.param.set_value("pid_attitude.pitch_kd", 0.1234)
    check(kd_set.wait(5), "no callback for the written value")
    time.sleep(0.3)
    cf.close_link()
    figures["unread"] = len(left)
    figures["cpu_flash"] = flash.get("v")
    check(not left, f"params never reported: {sorted(left)[:10]}")
    check(flash.get("v") == "1024", f"cpu.flash {flash}")
    check(abs(kd["v"] - 0.1234) < 1e-6, f"pitch_kd {kd}")
    return figures


def scenario_persistent(uris):
    figures = {}

    def get_state(cf, name):
        ev = threading.Event()
        out = {}

        def cb(n, state):
            out["s"] = state
            ev.set()
        cf.param.persistent_get_state(name, cb)
        check(ev.wait(5), f"no state for {name}")
        return out["s"]

    def call(fn, name):
        ev = threading.Event()
        out = {}

        def cb(n, success):
            out["ok"] = success
            ev.set()
        fn(name, callback=cb)
        check(ev.wait(5), f"no answer for {name}")
        return out["ok"]

    with connected(uris[0]) as scf:
        cf = scf.cf
        names = [f"{g}.{n}" for g, ps in cf.param.toc.toc.items() for n, e in ps.items()
                 if e.is_persistent()]
        figures["persistent"] = len(names)
        check(len(names) > 50, f"only {len(names)} persistent parameters")
        for n in names:
            check(get_state(cf, n) is not None, f"state of {n}")
        cf.param.set_value("ring.effect", 10)
        check(call(cf.param.persistent_store, "ring.effect"), "store failed")
        s = get_state(cf, "ring.effect")
        check(s.is_stored and s.stored_value == 10 and s.default_value == 6, f"state {s}")
    with connected(uris[0]) as scf:
        s = get_state(scf.cf, "ring.effect")
        figures["stored_after_reconnect"] = s.stored_value
        check(s.is_stored and s.stored_value == 10, f"lost across reconnect: {s}")
        check(call(scf.cf.param.persistent_clear, "ring.effect"), "clear failed")
        check(not get_state(scf.cf, "ring.effect").is_stored, "still stored")
    return figures


def echo_latency(uri, size, count):
    link = cflib.crtp.get_link_driver(uri)
    pk = CRTPPacket()
    pk.set_header(CRTPPort.LINKCTRL, 0)
    lat = []
    for i in range(count):
        pk.data = struct.pack("<" + "I" * (size // 4), *[i] * (size // 4))
        t0 = time.time()
        link.send_packet(pk)
        while True:
            ack = link.receive_packet(-1)
            if ack.port == CRTPPort.LINKCTRL and ack.channel == 0:
                break
        lat.append((time.time() - t0) * 1000)
        check(struct.unpack("<I", ack.data[0:4])[0] == i, "echo out of order")
    link.close()
    return min(lat)


def echo_bandwidth(uri, size, count):
    link = cflib.crtp.get_link_driver(uri, link_error_callback=lambda e: None)
    t0 = time.time()
    for i in range(count):
        pk = CRTPPacket()
        pk.set_header(CRTPPort.LINKCTRL, 0)
        pk.data = struct.pack("<" + "I" * (size // 4), *[i] * (size // 4))
        link.send_packet(pk)
    for i in range(count):
        while True:
            ack = link.receive_packet(2)
            check(ack is not None, f"echo {i} of {count} never came")
            if ack.port == CRTPPort.LINKCTRL and ack.channel == 0:
                break
        check(struct.unpack("<I", ack.data[0:4])[0] == i, f"echo {i}: stale or lost")
    link.close()
    return count / (time.time() - t0)


def stm_connected(uri):
    link = cflib.crtp.get_link_driver(uri)
    pk = CRTPPacket()
    pk.set_header(CRTPPort.LINKCTRL, 0)
    pk.data = b"test"
    link.send_packet(pk)
    for _ in range(10):
        ack = link.receive_packet(0.1)
        if ack is not None and ack.data == pk.data:
            link.close()
            return True
    link.close()
    return False


def scenario_link(uris):
    uri = uris[0]
    figures = {}
    for size in (4, 28):
        figures[f"latency_ms_s{size}"] = round(echo_latency(uri, size, 200), 3)
        # Each burst on a new socket, right after the previous one: no stale echoes.
        figures[f"bandwidth_pps_s{size}"] = round(echo_bandwidth(uri, size, 1000), 1)
    check(stm_connected(uri), "echo unanswered before power-down")
    s = PowerSwitch(uri)
    s.stm_power_down()
    s.close()
    check(not stm_connected(uri), "STM32 answered while powered down")
    s = PowerSwitch(uri)
    s.stm_power_up()
    s.close()
    time.sleep(0.5)
    check(stm_connected(uri), "STM32 silent after power-up")
    return figures


SCENARIOS = {
    "names": scenario_names,
    "motion": scenario_motion,
    "trajectory": scenario_trajectory,
    "swarm": scenario_swarm,
    "logging": scenario_logging,
    "params": scenario_params,
    "persistent": scenario_persistent,
    "link": scenario_link,
}


def main():
    if len(sys.argv) < 3 or sys.argv[1] not in SCENARIOS:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    cflib.crtp.init_drivers()
    try:
        figures = SCENARIOS[sys.argv[1]](sys.argv[2:])
    except CheckFailed as e:
        print(f"check failed: {e}", file=sys.stderr)
        sys.exit(1)
    print("figures: " + json.dumps(figures), flush=True)
    sys.exit(0)


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""The paper's experiment as three stations in three network namespaces
(issue 14 item 5; README "Three stations in network namespaces").

  three_stations.py case NAME [OUT]   run one ctest case through
                                      `scripts/netns_stations.sh session`, then check it
  three_stations.py paper [SECONDS] [OUT]   the whole paper timeline (190.5 s)
  three_stations.py delay SECONDS [OUT [clinician|patient|both]]   the nominal case, a
                                      world link delayed SECONDS one way from script 6 s
                                      (haptic_delay, robot_lag)
  three_stations.py check OUT KIND    check a session folder (KIND: nominal, paper,
                                      impairments, delay)

Every figure is read from what the stations wrote: palpa run's run folder
(summary.json, report.md, telemetry.csv at 1 kHz), the worlds' logs, the
cut times the script took (cuts.txt, unix time) and the switch's nftables
counters. Prints the figures (and OUT/figures.json); exits 1 naming every
check that failed. Needs root (ip netns), iproute2 and nftables: without
them the script fails with a message, it does not skip.
"""
import csv
import json
import math
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPT = os.path.join(ROOT, "scripts", "netns_stations.sh")

# Bars (issue 14 item 5, the in-process figures of the paper, Sec. IV).
FORCE_RMS_MAX_N = 0.25
CONVERGENCE_S = (0.5, 0.1)  # 0.5 s +- 0.1 s
HAPTIC_SD_MAX_N = 0.21
# The passivity observer's lowest energy (haptics/renderer.hpp step 5): the
# controller's damping (at most 100 N s/m) dissipates a deficit over a few
# ticks, so E_obs dips below zero in process too: -5.0 mJ over the nominal
# case's timeline in `palpa sim` (lock-step, no network; damping on 15651 of
# its ticks). Bar: not below twice that.
ENERGY_MIN_J = -10e-3

# The stations' link timeouts (the --set of every case, on both sides;
# config/devices/three_stations.yaml has the backends' stale_after_s).
# 50 missed control periods in a row (not the product's default 5) for the
# same reason: the control thread is SCHED_FIFO 80 and its own tick's work is
# at most ~0.5 ms here (report.md "Control ticks": work max 460 us), but this
# VM's vCPUs are descheduled by its host, which no priority inside the guest
# prevents: palpa run woke 2.8 ms late in a nominal run at load 2, and a CI
# run SafeStopped on `overrun` (5 periods) while both world stations' own
# physics threads missed 10 and 12 periods. 50 is half the links' timeouts
# below; the robot's command watchdog holds the arm whatever the product does.
LINK = [
    "supervisor.robot_timeout_s=0.1",
    "supervisor.force_timeout_s=0.1",
    "supervisor.haptic_timeout_s=0.2",
    "supervisor.max_consecutive_overruns=50",
]
# 100 ms: 100 periods of the 1 kHz links. A lab PC does with 20 ms (config/
# devices/ros2_arm_ft.yaml); on this shared 2-core VM at load 15 both world
# stations' links stalled for ~0.1 s at once (robot and sensor stale 56 ms
# past 50 ms limits, the world's physics 101 periods late).
ROBOT_STALE_S = 0.1  # the backends' stale_after_s and the supervisor's timeouts
HAPTIC_STALE_S = 0.2


def seg(a, b, tx=0.0, tz=0.0, rz=0.0):
    return (f"{{start_s: {a}, end_s: {b}, translation_m: [{tx}, 0.0, {tz}], "
            f"rotation_tu_rad: [0.0, 0.0, {rz}]}}")


# The 40 s timeline of the nominal case (the paper's, compressed; script
# times, t = 0 when the worlds' timeline starts; palpa's own t = 0 comes 2 to
# 5 s later, after discovery and its start-up calibration): palpation from
# palpa's t = 0 (oscillation 2.5 s later), teleoperation from 9 s with three
# motions and their rests (x, rotation about z, x back), haptic feedback from
# 19 s, the square path from 20 s, 6 repetitions (16.5 s).
NOMINAL = LINK + [
    "operator.teleoperation_button_s=9.0",
    "operator.handler_segments=[" + ", ".join([
        seg(10.0, 11.5, tx=0.010), seg(13.0, 14.5, rz=0.10), seg(16.0, 17.5, tx=-0.010)]) + "]",
    "operator.haptic_button_s=19.0",
    "operator.haptic_path.start_s=20.0",
    "operator.haptic_path.repetitions=6",
]
# The impairments case: 1 % random loss on the clinician link throughout;
# one motion, the clinician link cut 0.3 s at script 10.5 s (in
# teleoperation, after the motion's convergence), the operator's reset at
# 13 s, haptic feedback from 14 s, 2 repetitions of the path from 15 s; then
# the patient link cut 0.5 s at script 18.5 s (palpa's t = 13.5 to 17.5 s:
# its timeline starts 1 to 5 s after the worlds', with the machine's load).
IMPAIRMENTS = LINK + [
    "operator.teleoperation_button_s=7.0",
    "operator.handler_segments=[" + seg(8.0, 9.5, tx=0.008) + "]",
    "operator.resets_s=[13.0]",
    "operator.haptic_button_s=14.0",
    "operator.haptic_path.start_s=15.0",
    "operator.haptic_path.repetitions=2",
]

# name: (palpa's seconds, the --set list of all three, the session's options;
# --cut times on the script's clock)
CASES = {
    "nominal": (40, NOMINAL, []),
    "impairments": (20, IMPAIRMENTS, ["--loss", "10", "--cut", "clinician:10.5:0.3", "--cut", "patient:18.5:0.5"]),
}


def sets_args(sets):
    out = []
    for s in sets:
        out += ["--set", s]
    return out


def read_telemetry(path):
    with open(path, newline="") as f:
        r = csv.reader(f)
        head = next(r)
        col = {n: i for i, n in enumerate(head)}
        rows = list(r)
    return col, rows


def num(x):
    try:
        return float(x)
    except ValueError:
        return math.nan


class Checks:
    def __init__(self):
        self.failed = []

    def require(self, ok, what):
        print(("  ok   " if ok else "  FAIL ") + what)
        if not ok:
            self.failed.append(what)


def report_note(report, pattern):
    m = re.search(pattern, report)
    return m


def world_summary(log):
    m = re.search(r"world: ([0-9.]+) s in ([0-9.]+) s wall, (\d+) missed periods \((\d+) ticks run by the standby "
                  r"thread\); published (\d+) joint states, "
                  r"(\d+) wrenches, (\d+) handler poses, (\d+) RF frames \((\d+) boundaries skipped, ([0-9.]+) ms per "
                  r"frame\), (\d+) dropped; received (\d+) velocity, (\d+) twist \((\d+) bad\), (\d+) force commands; "
                  r"watchdog held the arm (\d+) ticks", log)
    if not m:
        return None
    keys = ["simulated_s", "wall_s", "missed", "standby_ticks", "joint_states", "wrenches", "poses", "rf_frames", "rf_skipped",
            "rf_ms_per_frame", "dropped", "velocity", "twist", "bad", "force", "watchdog_ticks"]
    return {k: float(v) for k, v in zip(keys, m.groups())}


def check(out, kind):
    c = Checks()
    run = os.path.join(out, "run")
    if not os.path.exists(os.path.join(run, "summary.json")):
        print(f"three stations ({kind}): FAIL palpa run wrote no summary.json; its output:\n" +
              open(os.path.join(out, "run.log")).read())
        return 1
    summ = json.load(open(os.path.join(run, "summary.json")))
    report = open(os.path.join(run, "report.md")).read()
    rc = int(open(os.path.join(out, "run.rc")).read().strip())
    col, rows = read_telemetry(os.path.join(run, "telemetry.csv"))
    logs = {s: open(os.path.join(out, f"{s}.log")).read() for s in ("patient", "clinician")}
    worlds = {s: world_summary(logs[s]) for s in logs}
    alive = open(os.path.join(out, "alive.txt")).read().split()
    alive = {alive[0]: alive[1] == "1", alive[2]: alive[3] == "1"}
    m = report_note(report, r"timeline t = 0 at unix time ([0-9.]+) s")
    t0_unix = float(m.group(1)) if m else math.nan
    cuts = []
    for line in open(os.path.join(out, "cuts.txt")):
        st, a, a2, b = line.split()
        cuts.append((st, float(a) - t0_unix, float(a2) - t0_unix, float(b) - t0_unix))

    t = [num(r[col["t"]]) for r in rows]
    mode = [r[col["mode"]] for r in rows]
    degraded = [r[col["degraded"]] for r in rows]
    fault = [r[col["fault"]] for r in rows]
    reached = sorted(set(mode), key=["idle", "palpation", "teleoperation", "haptic_feedback", "safe_stop"].index)
    fig = {"kind": kind, "run_rc": rc, "modes": reached, "simulated_s": summ["simulated_s"],
           "wall_s": summ["wall_s"], "faults": summ["faults"]}
    fig["force_rms_error_N"] = {p: v for p, v in summ["force_rms_error_N"].items()
                                if summ["force_samples"][p] > 0}
    fig["teleop_convergence_s"] = summ["teleop_convergence_s"]
    fig["haptic_max_sd_N"] = summ["haptic_max_sd_N"]
    fig["haptic_complete_repetitions"] = summ["haptic_complete_repetitions"]
    fig["haptic_energy_min_J"] = summ.get("haptic_energy_min_J")
    fig["haptic_damping_ticks"] = summ.get("haptic_damping_ticks")
    fig["tick_timing_us"] = summ.get("tick_timing_us")
    fig["missed_periods"] = summ.get("missed_periods")
    fig["rf_frames_taken"] = summ["rf_frames"]
    fig["rf_frames_per_s"] = summ["rf_frames"] / summ["simulated_s"] if summ["simulated_s"] > 0 else 0.0
    m = report_note(report, r"RF frames taken: (\d+); frame boundaries with elastography still busy \(frame "
                            r"dropped\): (\d+); elastograms not published: (\d+)")
    if m:
        fig["elasto_busy_boundaries"], fig["elastograms_rejected"] = int(m.group(2)), int(m.group(3))
    fig["worlds"] = worlds
    m = report_note(report, r"operator script aligned on the handler's buttons: ([^\n]*)")
    fig["alignment"] = m.group(1) if m else None
    # Exact priority (Eq. 10-11): along y_cp the probe moves by the force task alone.
    dev = 0.0
    n_prio = 0
    for r in rows:
        if r[col["mode"]] in ("teleoperation", "haptic_feedback"):
            n_prio += 1
            dev = max(dev, abs(num(r[col["vp_1"]]) - num(r[col["v_f_y"]])))
    fig["priority_max_deviation_m_per_s"] = dev
    fig["priority_rows"] = n_prio

    print(f"three stations ({kind}): {out}")
    c.require(math.isfinite(t0_unix), "report.md gives the timeline's start (unix time)")
    c.require(worlds["patient"] is not None and worlds["clinician"] is not None,
              "both world stations ended with their summary line (no crash)")
    c.require(alive.get("patient", False) and alive.get("clinician", False),
              "both world stations were alive when palpa run ended")
    c.require(fig["rf_frames_taken"] > 0, f"RF frames reached the product: {fig['rf_frames_taken']} "
                                          f"({fig['rf_frames_per_s']:.1f} frames/s)")
    running = [v for p, v in fig["force_rms_error_N"].items()]
    for p, v in fig["force_rms_error_N"].items():
        if p == "approach":  # the contact transient from the air before Eq. (1)'s oscillation: no bar
            print(f"  --   force RMS error in approach (the contact transient, not a paper phase): {v:.4f} N")
            continue
        c.require(v <= FORCE_RMS_MAX_N, f"force RMS error in {p}: {v:.4f} N <= {FORCE_RMS_MAX_N} N")
    c.require(len(running) > 0, "force samples in at least one phase")
    if n_prio > 0:
        c.require(dev < 1e-9, f"exact priority: max |vp_y - v_f_y| = {dev:.3g} m/s over {n_prio} rows")

    def convergence():
        conv = fig["teleop_convergence_s"]
        c.require(len(conv) > 0, f"teleoperation convergence measured ({len(conv)} stops)")
        for v in conv:
            ok = v is not None and abs(v - CONVERGENCE_S[0]) <= CONVERGENCE_S[1]
            c.require(ok, f"teleoperation convergence {v} s within {CONVERGENCE_S[0]} +- {CONVERGENCE_S[1]} s")

    def passive():
        e = fig["haptic_energy_min_J"]
        c.require(e is not None and e >= ENERGY_MIN_J,
                  f"haptic loop passive: lowest observed energy {e} J >= {ENERGY_MIN_J} J "
                  f"(damping on {fig['haptic_damping_ticks']} ticks)")

    if kind in ("nominal", "paper", "delay"):
        if kind != "delay":
            c.require(rc == 0 and not summ["faults"], f"no SafeStop (exit code {rc}, faults {summ['faults']})")
            c.require(all(d == "" for d in degraded), "no degraded state")
        if kind == "nominal":
            c.require(reached[:4] == ["idle", "palpation", "teleoperation", "haptic_feedback"] or
                      reached[:3] == ["palpation", "teleoperation", "haptic_feedback"],
                      f"palpation, teleoperation and haptic feedback reached (modes {reached})")
        if "teleoperation" in reached:
            convergence()
        if "haptic_feedback" in reached:
            sd = fig["haptic_max_sd_N"]
            c.require(fig["haptic_complete_repetitions"] >= 2,
                      f"{fig['haptic_complete_repetitions']} complete haptic repetitions")
            if kind != "delay":
                c.require(sd is not None and sd <= HAPTIC_SD_MAX_N, f"haptic max SD {sd} N <= {HAPTIC_SD_MAX_N} N")
            passive()
    elif kind == "impairments":
        ccut = [x for x in cuts if x[0] == "clinician"]
        pcut = [x for x in cuts if x[0] == "patient"]
        c.require(len(ccut) == 1 and len(pcut) == 1, "the clinician link was cut once, then the patient link")
        stops = [i for i, f in enumerate(fault) if f != ""]
        first_stop_t = t[stops[0]] if stops else math.inf
        # 1. The clinician link: 1 % loss throughout, cut 0.3 s in teleoperation.
        nft = open(os.path.join(out, "nft.txt")).read()
        drops = [int(x) for x in re.findall(r"counter packets (\d+) bytes \d+ drop", nft)]
        fig["clinician_frames_dropped"] = sum(drops)
        c.require(sum(drops) > 0, f"the 1 % loss dropped frames on the clinician link: {sum(drops)}")
        if pcut:
            c.require(first_stop_t >= pcut[0][1],
                      f"the session kept running until the patient cut: first SafeStop at t = {first_stop_t:.3f} s, "
                      f"the cut at {pcut[0][1]:.3f} s")
        lost = [i for i, d in enumerate(degraded) if d == "haptic_lost"]
        if ccut and lost:
            _, a, a2, b = ccut[0]
            first = t[lost[0]]
            fig["haptic_lost_reaction_s"] = first - a2
            fig["clinician_cut_s"] = [a2, b]
            c.require(a <= first <= a2 + HAPTIC_STALE_S + 0.1,
                      f"haptic_lost at t = {first:.3f} s, {first - a2:.3f} s after the cut at {a2:.3f} s "
                      f"(haptic timeout {HAPTIC_STALE_S} s)")
            c.require(mode[lost[0]] == "palpation", f"haptic_lost: palpation holding F0 ({mode[lost[0]]})")
            after = [i for i in range(lost[-1] + 1, len(rows)) if mode[i] == "haptic_feedback"]
            c.require(len(after) > 0 and degraded[lost[-1] + 1] == "",
                      "recovered: degraded cleared by the operator's reset, haptic feedback entered after it")
        else:
            c.require(False, "haptic_lost seen after the clinician cut")
        if "haptic_feedback" in reached:
            passive()
        # 2. The patient link cut: SafeStop by the link watchdogs.
        c.require(rc == 3 and len(summ["faults"]) >= 1, f"SafeStop (exit code {rc}, faults {summ['faults']})")
        if pcut and stops:
            _, a, a2, b = pcut[0]
            first = first_stop_t
            fig["patient_cut_s"] = [a2, b]
            fig["safe_stop_cause"] = fault[stops[0]]
            fig["safe_stop_reaction_s"] = [first - a2, first - a]
            c.require(fault[stops[0]] in ("robot_stale", "force_stale"),
                      f"the cause is a link watchdog's: {fault[stops[0]]} (robot_stale or force_stale)")
            c.require(a <= first <= a2 + ROBOT_STALE_S + 0.03,
                      f"SafeStop at t = {first:.3f} s, {first - a2:.3f} to {first - a:.3f} s after the cut began "
                      f"(timeouts {ROBOT_STALE_S} s)")
        else:
            c.require(False, "a SafeStop after the patient cut")
        w = worlds["patient"]
        if w:
            c.require(w["joint_states"] >= 0.95 * w["simulated_s"] * 1000,
                      f"the patient station published throughout: {w['joint_states']:.0f} joint states in "
                      f"{w['simulated_s']} s")
    print("figures: " + json.dumps(fig, default=str))
    with open(os.path.join(out, "figures.json"), "w") as f:
        json.dump(fig, f, indent=1, default=str)
    if c.failed:
        print(f"three stations ({kind}): {len(c.failed)} check(s) failed")
        return 1
    print(f"three stations ({kind}): all checks passed")
    return 0


def run_case(name, out):
    if os.geteuid() != 0:
        print("three_stations: needs root (ip netns, veth pairs, nftables); CI runs it as root", file=sys.stderr)
        return 1
    seconds, sets, opts = CASES[name]
    cmd = ["bash", SCRIPT, "session", out, str(seconds)] + opts + sets_args(sets)
    r = subprocess.run(cmd)
    if r.returncode != 0:
        print(f"three_stations: {' '.join(cmd[:4])} failed with exit code {r.returncode}", file=sys.stderr)
        for f in ("run.log", "patient.log", "clinician.log"):
            p = os.path.join(out, f)
            if os.path.exists(p):
                print(f"--- {f}\n" + open(p).read()[-3000:], file=sys.stderr)
        return 1
    rc = check(out, name)
    if rc != 0:
        print("--- run.log\n" + open(os.path.join(out, "run.log")).read()[-3000:], file=sys.stderr)
    return rc


def run_session(out, seconds, sets, opts, kind):
    if os.geteuid() != 0:
        print("three_stations: needs root (ip netns, veth pairs, nftables)", file=sys.stderr)
        return 1
    r = subprocess.run(["bash", SCRIPT, "session", out, str(seconds)] + opts + sets_args(sets))
    if r.returncode != 0:
        return 1
    return check(out, kind)


def main(argv):
    if argv and argv[0] == "paper":
        # The whole paper timeline (scenarios/paper.yaml), the same link timeouts.
        seconds = float(argv[1]) if len(argv) > 1 else 190.5
        out = argv[2] if len(argv) > 2 else os.path.join(ROOT, "runs", "three-stations-paper")
        return run_session(out, seconds, LINK, [], "paper")
    if len(argv) >= 2 and argv[0] == "delay":
        # The nominal case with a world link delayed DELAY s one way by palpa's
        # own delay lines, from script 6 s (after palpa's start-up calibration)
        # on: LINK clinician (the haptic samples, haptic_delay), patient (the
        # robot's states and commands, robot_lag) or both (default).
        d = float(argv[1])
        out = argv[2] if len(argv) > 2 else os.path.join(ROOT, "runs", f"three-stations-delay-{argv[1]}")
        link = argv[3] if len(argv) > 3 else "both"
        seconds, sets, _ = CASES["nominal"]
        opts = []
        if d > 0 and link in ("clinician", "both"):
            opts += ["--clinician-fault", f"haptic_delay:6:1000:{d}"]
        if d > 0 and link in ("patient", "both"):
            opts += ["--patient-fault", f"robot_lag:6:1000:{d}"]
        return run_session(out, seconds, sets, opts, "delay")
    if len(argv) >= 2 and argv[0] == "case" and argv[1] in CASES:
        out = argv[2] if len(argv) > 2 else os.path.join(os.environ.get("TMPDIR", "/tmp"), f"palpa-3st-{argv[1]}")
        return run_case(argv[1], out)
    if len(argv) == 3 and argv[0] == "check":
        return check(argv[1], argv[2])
    print(__doc__, file=sys.stderr)
    print(f"cases: {', '.join(CASES)}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

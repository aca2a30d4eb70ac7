#!/usr/bin/python3
"""Benchmarks and the paper's experiments for ispace_mapshare (not tests: they write figures).

  scripts/bench        -> bench/results.json + BENCHMARKS.md (with bench/slam.md when present)
  scripts/bench slam   -> bench/slam.md + .json: the robot SLAM, improved proposal vs MRPT's step
  scripts/bench refine -> bench/refine.md + .json: the joint refinement, before / after, 50 seeds
  scripts/bench refine --no-guess [--no-live-robot-fit] [--no-live-search] [--no-robot-detection]
      -> bench/noguess[_nolive][_nosearch][_nodet].md: no initial pose
  scripts/experiments  -> bench/experiments.md (+ .json)

Every figure comes from the replay's own report.json (wall time measured inside the process,
per-scan latency percentiles) and the OS accounting of the child processes (peak memory).
"""
import argparse, bisect, gzip, json, math, os, resource, statistics, subprocess, sys, time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(HERE, ".ws", "devel", "lib", "ispace_mapshare")
SCENARIO = os.path.join(HERE, "config", "scenarios", "paper_corridor.yaml")


def run(cmd):
    """Runs cmd; returns its own peak RSS in KiB (wait4: this child alone, not the running maximum
    over every child, which RUSAGE_CHILDREN gives)."""
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    err = p.stderr.read()
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        sys.exit("command failed (%d): %s\n%s" % (p.returncode, " ".join(cmd), err[-2000:]))
    return usage.ru_maxrss


def simulate(out, seed, extra=()):
    if not os.path.exists(os.path.join(out, "scenario.bag")):
        run([os.path.join(BIN, "mapshare_simulate"), "--seed", str(seed), "--out", out] + list(extra))
    return out


def replay(sim, out, mode="proposed", seed=1, particles=None, figures=False, extra=(), profile="paper"):
    """mapshare_replay on a simulated run; the paper benchmarks use the paper profile."""
    cmd = [os.path.join(BIN, "mapshare_replay"), "--bag", sim + "/scenario.bag", "--sensors", sim + "/sensors.yaml",
           "--ground-truth", sim + "/ground_truth.yaml", "--ground-truth-trajectory", sim + "/ground_truth.tum",
           "--mode", mode, "--seed", str(seed), "--out", out, "--quiet", "--profile", profile] + list(extra)
    if particles:
        cmd += ["--particles", str(particles)]
    if not figures:
        cmd.append("--no-figures")
    rss = run(cmd)
    rep = json.load(open(os.path.join(out, "report.json")))
    rep["_peak_rss_mib"] = rss / 1024.0
    return rep


def phase_s(refinement):
    """The whole end-of-run phase (robot fits, joint solves, refined map, global searches); a report
    written before phase_s existed gives its solves and searches only."""
    return refinement.get("phase_s", refinement.get("seconds", 0.0))


def med(v):
    return statistics.median(v) if v else float("nan")


def sensor_errors(rep, key="error"):
    return [(s[key]["xy_m"], s[key]["yaw_deg"]) for s in rep["sensors"] if key in s]


def bench(args):
    tmp = os.path.join(HERE, "bench", "tmp")
    os.makedirs(tmp, exist_ok=True)
    res = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": "%d cores" % os.cpu_count()}
    # 1. Accuracy over seeds, initial guesses up to 1.5 m / 15 deg off.
    errs, paper_errs, all_ok, reps = [], [], 0, []
    for seed in range(1, args.seeds + 1):
        sim = simulate(os.path.join(tmp, "acc_%d" % seed), seed, ["--scenario", SCENARIO, "--guess-error", "1.5,15"])
        rep = replay(sim, os.path.join(tmp, "acc_%d_rep" % seed), "proposed", seed)
        reps.append(rep)
        e = sensor_errors(rep)
        errs += e
        paper_errs += sensor_errors(rep, "most_matched_error")
        all_ok += all(xy < 0.03 and yaw < 0.5 for xy, yaw in e)
        print("accuracy seed %d: %s" % (seed, " ".join("%.3fm/%.2fdeg" % x for x in e)), flush=True)
    ok = [xy < 0.1 and yaw < 1.0 for xy, yaw in errs]
    res["accuracy"] = {
        "seeds": args.seeds, "guess_error": "up to 1.5 m / 15 deg", "sensor_runs": len(errs),
        "success_rate_0.1m_1deg": sum(ok) / max(1, len(ok)),
        "runs_all_sensors_within_0.03m_0.5deg": all_ok / max(1, args.seeds),
        "xy_m": {"median": med([e[0] for e in errs]), "p90": sorted(e[0] for e in errs)[int(0.9 * (len(errs) - 1))]},
        "yaw_deg": {"median": med([e[1] for e in errs]), "p90": sorted(e[1] for e in errs)[int(0.9 * (len(errs) - 1))]},
        "paper_estimator_xy_m_median": med([e[0] for e in paper_errs]),
        "paper_estimator_yaw_deg_median": med([e[1] for e in paper_errs]),
        "slam_ate_rmse_m_median": med([r["slam"]["ate_rmse_m"] for r in reps]),
    }
    res["speed"] = {
        "realtime_factor_median": med([r["timing"]["realtime_factor"] for r in reps]),
        "scan_ms_p50_median": med([r["timing"]["scan_ms_p50"] for r in reps]),
        "scan_ms_p99_median": med([r["timing"]["scan_ms_p99"] for r in reps]),
        "peak_rss_mib": max(r["_peak_rss_mib"] for r in reps),
        "particles": reps[0]["particles"],
    }
    # 2. Plugin overhead: proposed vs none on the same bags, paired per seed.
    # Mode none refines nothing at the end, so the proposed run is timed with and without its final
    # joint refinement (the online cost of the term and the filters; the refinement's own cost).
    ratios, online = [], []
    for seed in range(1, args.overhead_seeds + 1):
        sim = os.path.join(tmp, "acc_%d" % seed)
        a = replay(sim, os.path.join(tmp, "ovh_p_%d" % seed), "proposed", seed)["timing"]["wall_s"]
        b = replay(sim, os.path.join(tmp, "ovh_n_%d" % seed), "none", seed)["timing"]["wall_s"]
        c = replay(sim, os.path.join(tmp, "ovh_o_%d" % seed), "proposed", seed, extra=["--no-refine"])["timing"]["wall_s"]
        ratios.append(a / b)
        online.append(c / b)
    res["plugin_overhead"] = {"pairs": len(ratios), "time_proposed_over_none_median": med(ratios),
                              "min": min(ratios), "max": max(ratios),
                              "online_median": med(online), "online_min": min(online), "online_max": max(online)}
    # 3. Scaling with sensors (random buildings) and particles.
    scal = []
    for n in args.sensor_counts:
        sim = simulate(os.path.join(tmp, "bld_%d" % n), 1, ["--random-building", str(n), "--robot-rate", "10", "--sensor-rate", "2"])
        rep = replay(sim, os.path.join(tmp, "bld_%d_rep" % n), "proposed", 1)
        cmp = sum(s.get("comparisons", 0) for s in rep["sensors"])
        scal.append({"sensors": n, "realtime_factor": rep["timing"]["realtime_factor"], "wall_s": rep["timing"]["wall_s"],
                     "bag_s": rep["timing"]["bag_s"], "scan_ms_p50": rep["timing"]["scan_ms_p50"],
                     "scan_ms_p99": rep["timing"]["scan_ms_p99"], "comparisons": cmp,
                     "ms_per_bag_second": 1000 * rep["timing"]["wall_s"] / rep["timing"]["bag_s"],
                     "peak_rss_mib": rep["_peak_rss_mib"]})
        print("scaling sensors %d: %s" % (n, scal[-1]), flush=True)
    res["scaling_sensors"] = scal
    part = []
    for n in args.particle_counts:
        rep = replay(os.path.join(tmp, "acc_1"), os.path.join(tmp, "part_%d" % n), "proposed", 1, particles=n)
        part.append({"particles": n, "realtime_factor": rep["timing"]["realtime_factor"], "wall_s": rep["timing"]["wall_s"],
                     "scan_ms_p99": rep["timing"]["scan_ms_p99"], "ate_rmse_m": rep["slam"]["ate_rmse_m"]})
        print("scaling particles %d: %s" % (n, part[-1]), flush=True)
    res["scaling_particles"] = part
    with open(os.path.join(HERE, "bench", "results.json"), "w") as f:
        json.dump(res, f, indent=2)
    write_benchmarks_md(res)
    print(json.dumps(res, indent=2))


def write_benchmarks_md(r):
    a, s, o = r["accuracy"], r["speed"], r["plugin_overhead"]
    L = ["# Benchmarks", "",
         "Written by `scripts/bench` on %s (%s); raw figures in `bench/results.json`. Targets from the" % (r["date"], r["machine"]),
         "replay issue; every number below is measured, met or not.", "",
         "## Accuracy on the paper scenario (%d seeds, initial guesses %s)" % (a["seeds"], a["guess_error"]), "",
         "What `mapshare_replay --profile paper` writes with its defaults: the sensor filters' estimates after the joint",
         "refinement at the end of the run (the filters alone are the 'before' column of the joint refinement section).", "",
         "| figure | measured | target |", "|---|---|---|",
         "| sensor runs within 0.1 m and 1 deg | %.0f %% of %d | - |" % (100 * a["success_rate_0.1m_1deg"], a["sensor_runs"]),
         "| runs with every sensor within 0.03 m and 0.5 deg | %.0f %% | >= 95 %% |" % (100 * a["runs_all_sensors_within_0.03m_0.5deg"]),
         "| sensor position error, median / p90 | %.3f / %.3f m | < 0.03 m |" % (a["xy_m"]["median"], a["xy_m"]["p90"]),
         "| sensor yaw error, median / p90 | %.2f / %.2f deg | < 0.5 deg |" % (a["yaw_deg"]["median"], a["yaw_deg"]["p90"]),
         "| the paper's estimator (comparison with most matched cells), median | %.3f m / %.2f deg | - |" % (a["paper_estimator_xy_m_median"], a["paper_estimator_yaw_deg_median"]),
         "| robot ATE RMSE (refined trajectory), median | %.3f m | - |" % a["slam_ate_rmse_m_median"], "",
         "## Speed (replay, one process, %d particles, the refinement included)" % s["particles"], "",
         "| figure | measured | target |", "|---|---|---|",
         "| real-time factor, median | %.1fx | >= 20x |" % s["realtime_factor_median"],
         "| per-scan latency p50 / p99 (median over seeds) | %.2f / %.2f ms | - |" % (s["scan_ms_p50_median"], s["scan_ms_p99_median"]),
         "| peak memory of a replay | %.0f MiB | - |" % s["peak_rss_mib"],
         "| plugin overhead: time(proposed) / time(none), median of %d pairs | %.2f (min %.2f, max %.2f) | <= 1.15 |" % (o["pairs"], o["time_proposed_over_none_median"], o["min"], o["max"])]
    if "online_median" in o:
        L.append("| ... the same without the final joint refinement (`--no-refine`: the online term and filters) | %.2f (min %.2f, max %.2f) | <= 1.15 |" % (
            o["online_median"], o["online_min"], o["online_max"]))
    L += ["",
         "## Scaling with the number of sensors (random buildings, robot laser 10 Hz, sensors 2 Hz)", "",
         "| sensors | bag s | wall s | ms per bag second | scan p50 / p99 ms | comparisons | peak MiB |", "|---|---|---|---|---|---|---|"]
    for x in r["scaling_sensors"]:
        L.append("| %d | %.0f | %.1f | %.1f | %.2f / %.2f | %d | %.0f |" % (x["sensors"], x["bag_s"], x["wall_s"], x["ms_per_bag_second"], x["scan_ms_p50"], x["scan_ms_p99"], x["comparisons"], x["peak_rss_mib"]))
    sc = r["scaling_sensors"]
    if len(sc) >= 2:
        a0, a1 = sc[0], sc[-1]
        L += ["", "From %d to %d sensors (%.0fx), the wall time per bag second grew %.1fx and the comparisons per bag second %.1fx;"
              % (a0["sensors"], a1["sensors"], a1["sensors"] / a0["sensors"], a1["ms_per_bag_second"] / a0["ms_per_bag_second"],
                 (a1["comparisons"] / a1["bag_s"]) / (a0["comparisons"] / a0["bag_s"])),
              "the per-scan p50 stays within %.2f-%.2f ms. The cost follows the sensors in range and the size"
              % (min(a["scan_ms_p50"] for a in sc), max(a["scan_ms_p50"] for a in sc)),
              "of the floor (not measured apart: every particle's grid, inserted into and copied at resampling, grows with it),",
              "not the total number of sensors."]
    L += ["",
          "## Scaling with particles (paper scenario, seed 1)", "", "| particles | real-time factor | wall s | scan p99 ms | ATE m |", "|---|---|---|---|---|"]
    for x in r["scaling_particles"]:
        L.append("| %d | %.1fx | %.1f | %.1f | %.3f |" % (x["particles"], x["realtime_factor"], x["wall_s"], x["scan_ms_p99"], x["ate_rmse_m"]))
    for extra in ("refine.md", "noguess.md", "noguess_nolive.md", "noguess_nodet.md", "noguess_nosearch_nodet.md", "views.md", "buildings.md", "search.md", "slam.md", "claimb.md", "reallogs.md", "fixedlogs.md", "fixedlogs_noguess.md", "crowd.md", "soak.md"):  # written by `scripts/bench refine` / `scripts/bench slam`
        path = os.path.join(HERE, "bench", extra)
        if os.path.exists(path):
            L += [""] + open(path).read().rstrip().split("\n")
    with open(os.path.join(HERE, "BENCHMARKS.md"), "w") as f:
        f.write("\n".join(L) + "\n")


def write_section(name, lines, rows=None):
    """bench/NAME.md (and NAME.json with \a rows), BENCHMARKS.md again with this section (when bench/results.json
    is there), and the section printed."""
    with open(os.path.join(HERE, "bench", name + ".md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    if rows is not None:
        with open(os.path.join(HERE, "bench", name + ".json"), "w") as f:
            json.dump(rows, f, indent=1)
    res_json = os.path.join(HERE, "bench", "results.json")
    if os.path.exists(res_json):
        write_benchmarks_md(json.load(open(res_json)))
    print("\n".join(lines))


def edited_ini(tmp, profile, tag, old, new):
    """The profile's ini with its text `old` (which must be there) replaced by `new`."""
    path = os.path.join(tmp, "%s_%s.ini" % (tag, profile))
    with open(os.path.join(HERE, "config", profile + ".ini")) as f:
        text = f.read()
    if old not in text:
        sys.exit("config/%s.ini lacks %r" % (profile, old))
    with open(path, "w") as f:
        f.write(text.replace(old, new, 1))
    return path


def mrpt_step_ini(tmp, profile):
    """The profile's ini with the improved proposal off: MRPT's own RBPF step (the old proposal)."""
    return edited_ini(tmp, profile, "mrpt_step", "[ImprovedProposal]\nenabled = 1", "[ImprovedProposal]\nenabled = 0")


def slam(args):
    """Robot SLAM alone: the improved proposal against MRPT's own step, same bags and seeds."""
    tmp = os.path.join(HERE, "bench", "tmp")
    os.makedirs(tmp, exist_ok=True)
    cases = [("paper scenario (profile paper)", ["--scenario", SCENARIO], "paper", args.seeds),
             ("paper scenario, perfect odometry, noiseless, no people (profile paper)",
              ["--scenario", SCENARIO, "--perfect", "--no-people"], "paper", args.seeds),
             ("random buildings (4 sensors), 30 m range (profile real)", ["--random-building", "4"], "real",
              args.building_seeds)]
    rows = []
    for name, sim_flags, profile, seeds in cases:
        configs = [("improved proposal (default)", []),
                   ("improved proposal without the window search (search_xy = search_yaw_deg = 0)",
                    ["--config", edited_ini(tmp, profile, "no_search", "[ImprovedProposal]\nenabled = 1",
                                            "[ImprovedProposal]\nenabled = 1\nsearch_xy = 0\nsearch_yaw_deg = 0")]),
                   ("MRPT's step (enabled = 0)", ["--config", mrpt_step_ini(tmp, profile)])]
        for ci, (cname, cflags) in enumerate(configs):
            ates, rbpf, rts, rss = [], [], [], []
            for seed in range(1, seeds + 1):
                tag = "slam_%s_%d" % ("".join(c for c in name if c.isalnum())[:24], seed)
                sim = simulate(os.path.join(tmp, tag), seed, sim_flags)
                rep = replay(sim, os.path.join(tmp, tag + "_%d" % ci), "proposed", seed,
                             extra=cflags, profile=profile)
                ates.append(rep["slam"]["ate_rmse_m"])
                f_ = rep.get("refinement", {})
                rbpf.append(f_["slam_before"]["ate_rmse_m"] if f_.get("ran") else rep["slam"]["ate_rmse_m"])
                rts.append(rep["timing"]["realtime_factor"])
                rss.append(rep["_peak_rss_mib"])
            rows.append({"case": name, "config": cname, "seeds": seeds, "ate_median": med(ates), "ate_max": max(ates),
                         "ate": ates, "rbpf_ate_median": med(rbpf), "rbpf_ate_max": max(rbpf), "rbpf_ate": rbpf,
                         "realtime_factor_median": med(rts), "peak_rss_mib": max(rss)})
            print("slam: %s / %s: RBPF ATE median %.3f max %.3f, refined %.3f / %.3f, %.1fx real time" % (
                name, cname, med(rbpf), max(rbpf), med(ates), max(ates), med(rts)), flush=True)
    L = ["## Robot SLAM (`scripts/bench slam`, %s)" % time.strftime("%Y-%m-%d %H:%M"), "",
         "ATE RMSE against the simulator's ground truth, in the same run for every proposal (same bags, same seeds,",
         "defaults otherwise): the RBPF's own trajectory (the best particle's) and, as `mapshare_replay` writes it, after",
         "the joint refinement at the end of the run. Targets of the SLAM issue: paper scenario median <= 0.03 m and",
         "worst <= 0.08 m; perfect odometry <= 0.02 m; random buildings median <= 0.04 m, none above 0.10 m; >= 20x real time.",
         "The real-time factor includes the refinement.", "",
         "| case | proposal | seeds | RBPF ATE median / worst m | refined ATE median / worst m | real-time factor | peak MiB |",
         "|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append("| %s | %s | %d | %.3f / %.3f | %.3f / %.3f | %.1fx | %.0f |" % (
            r["case"], r["config"], r["seeds"], r["rbpf_ate_median"], r["rbpf_ate_max"], r["ate_median"], r["ate_max"],
            r["realtime_factor_median"], r["peak_rss_mib"]))
    with open(os.path.join(HERE, "bench", "slam.md"), "w") as f:
        f.write("\n".join(L) + "\n")
    with open(os.path.join(HERE, "bench", "slam.json"), "w") as f:
        json.dump(rows, f, indent=1)
    print("\n".join(L))


def refine(args):
    """The joint refinement on the paper scenario: the same bags as the accuracy benchmark (guesses
    up to 1.5 m / 15 deg), defaults, two replays at a time (the machine has 2 cores)."""
    from concurrent.futures import ThreadPoolExecutor
    tmp = os.path.join(HERE, "bench", "tmp")
    os.makedirs(tmp, exist_ok=True)

    # Options that turn parts off (the baselines); each gets its own output files.
    off = [(args.no_live_robot_fit, "_nolive", "--no-live-robot-fit", "the robot's detections at the end only"),
           (args.no_live_search, "_nosearch", "--no-live-search", "the global search at the end only"),
           (args.no_robot_detection, "_nodet", "--no-robot-detection", "without the robot's detections, as the companion node by default")]
    off = [o for o in off if o[0]]
    tag = ("noguess" if args.no_guess else "ref") + "".join(o[1] for o in off)

    def one(seed):
        sim = simulate(os.path.join(tmp, "acc_%d" % seed), seed, ["--scenario", SCENARIO, "--guess-error", "1.5,15"])
        extra = []
        if args.no_guess:  # the same bags, every initial_pose removed
            y = os.path.join(tmp, "acc_%d" % seed, "sensors_no_guess.yaml")
            with open(os.path.join(sim, "sensors.yaml")) as f, open(y, "w") as g:
                g.writelines(l for l in f if "initial_pose:" not in l and "initial_sigma:" not in l)
            extra = ["--sensors", y]
        extra = extra + [o[2] for o in off]
        rep = replay(sim, os.path.join(tmp, "%s_%d_rep" % (tag, seed)), "proposed", seed, extra=extra)
        f = rep["refinement"]
        after = sensor_errors(rep)
        before = [(x["error_before"]["xy_m"], x["error_before"]["yaw_deg"]) for x in f.get("sensors", []) if "error_before" in x]
        row = {"seed": seed, "ran": f["ran"], "before": before, "after": after,
               "local": sensor_errors(rep, "local_error"),
               "ate_before": f["slam_before"]["ate_rmse_m"] if f["ran"] else rep["slam"]["ate_rmse_m"],
               "ate_after": rep["slam"]["ate_rmse_m"], "seconds": f.get("seconds", 0.0), "phase_s": phase_s(f),
               "wall_s": rep["timing"]["wall_s"], "bag_s": rep["timing"]["bag_s"],
               "unobservable": sum(1 for x in f.get("sensors", []) if x["refined"] and not x["observable"]),
               "states": [x["state"] for x in rep["sensors"]],
               # the live estimates at the end of the bag (filters + live robot fits)
               "mapping": sensor_errors(rep, "mapping_error"),
               "seeds": sum(x.get("robot_seeds", 0) for x in rep["sensors"]),
               "search_seeds": sum(x.get("search_seeds", 0) for x in rep["sensors"]),
               "live_fit_s": rep["timing"].get("live_fit_s", 0.0),
               "live_search_s": rep["timing"].get("live_search_s", 0.0),
               # each sensor placed by the global search: search + its fits (s), and the map searched
               "relocations_s": [x["seconds"] for x in f.get("relocated", [])],
               "map": map_size(os.path.join(tmp, "%s_%d_rep" % (tag, seed)))}
        print("refine seed %d: sensors %s -> %s, ATE %.3f -> %.3f, %.2f s" % (
            seed, " ".join("%.3f" % e[0] for e in before), " ".join("%.3f" % e[0] for e in after),
            row["ate_before"], row["ate_after"], row["seconds"]), flush=True)
        return row

    with ThreadPoolExecutor(max_workers=2) as ex:
        rows = list(ex.map(one, range(1, args.seeds + 1)))

    def pct(v, q):
        v = sorted(v)
        return v[int(q * (len(v) - 1))] if v else float("nan")
    b = [e for r in rows for e in r["before"]]
    a = [e for r in rows for e in r["after"]]
    within = lambda es, xy, yaw: sum(1 for r in rows if r["after"] and all(e[0] < xy and e[1] < yaw for e in es(r)))
    runs_02 = within(lambda r: r["after"], 0.02, 0.3)
    runs_03 = within(lambda r: r["after"], 0.03, 0.5)
    runs_05 = within(lambda r: r["after"], 0.05, 0.5)
    gross = sum(1 for e in a if e[0] > 0.2)
    pairs = [(e, st) for r in rows for e, st in zip(r["after"], r["states"])]
    wrong_conv = sum(1 for e, st in pairs if e[0] > 0.2 and st == "converged")
    incons = sum(1 for e, st in pairs if st == "inconsistent")
    incons_bad = sum(1 for e, st in pairs if st == "inconsistent" and e[0] > 0.2)
    frac = [r.get("phase_s", r["seconds"]) / r["wall_s"] for r in rows if r["wall_s"] > 0]
    n = len(rows)
    conv = [(e, st) for e, st in pairs if st == "converged"]
    wrong_conv_05 = sum(1 for e, st in conv if e[0] > 0.05 or e[1] > 0.5)
    within_05 = sum(1 for e, st in pairs if e[0] <= 0.05 and e[1] <= 0.5)
    flagged = sum(1 for e, st in pairs if st != "converged")
    title = ("## No initial guess (`scripts/bench refine --no-guess`, %s)" if args.no_guess else
             "## Joint refinement (`scripts/bench refine`, %s)") % time.strftime("%Y-%m-%d %H:%M")
    if off:
        title = title.replace("`, ", " %s`: %s, " % (" ".join(o[2] for o in off), "; ".join(o[3] for o in off)), 1)
    L = [title, "",
         ("Paper scenario, %d seeds, every `initial_pose` removed (the filters start global; the robot's detections, or else the global search, place the sensors), defaults." % n
          if args.no_guess else
          "Paper scenario, %d seeds, initial guesses up to 1.5 m / 15 deg, defaults (`mapshare_replay` refines at the end)." % n),
         "Before = where each sensor's final fit started: its filter's final estimate (what the tables above measure)",
         "moved with the refined path around it, or its fit to the robot's detections; after = the refined poses.", "",
         "| figure | before | after | target |", "|---|---|---|---|",
         "| sensor position error, median / p90 / max | %.3f / %.3f / %.3f m | %.3f / %.3f / %.3f m | - |" % (
             med([e[0] for e in b]), pct([e[0] for e in b], 0.9), max(e[0] for e in b), med([e[0] for e in a]), pct([e[0] for e in a], 0.9), max(e[0] for e in a)),
         "| sensor yaw error, median / p90 / max | %.2f / %.2f / %.2f deg | %.2f / %.2f / %.2f deg | - |" % (
             med([e[1] for e in b]), pct([e[1] for e in b], 0.9), max(e[1] for e in b), med([e[1] for e in a]), pct([e[1] for e in a], 0.9), max(e[1] for e in a)),
         "| runs with every sensor within 0.02 m and 0.3 deg | - | %.0f %% | >= 95 %% |" % (100.0 * runs_02 / n),
         "| ... in the map around each sensor (report.json's local_error: the refined path within its monitoring range fitted onto the truth first) | - | %.0f %% | - |" % (
             100.0 * sum(1 for r in rows if r.get("local") and all(e[0] < 0.02 and e[1] < 0.3 for e in r["local"])) / n),
         "| runs with every sensor within 0.03 m and 0.5 deg | - | %.0f %% | - |" % (100.0 * runs_03 / n),
         "| runs with every sensor within 0.05 m and 0.5 deg | - | %.0f %% | - |" % (100.0 * runs_05 / n),
         "| gross failures (a sensor > 0.2 m off) | %d | %d | 0 |" % (sum(1 for e in b if e[0] > 0.2), gross),
         "| ... of which reported converged (a wrong converged) | - | %d | 0 |" % wrong_conv,
         "| sensors flagged inconsistent (robot points in their free space) / of them truly > 0.2 m off | - | %d / %d | - |" % (incons, incons_bad),
         "| robot ATE RMSE, median / max | %.3f / %.3f m | %.3f / %.3f m | median <= 0.02 m |" % (
             med([r["ate_before"] for r in rows]), max(r["ate_before"] for r in rows), med([r["ate_after"] for r in rows]), max(r["ate_after"] for r in rows)),
         "| sensors flagged unobservable | - | %d of %d | - |" % (sum(r["unobservable"] for r in rows), len(a)),
         "| sensors within 0.05 m and 0.5 deg / flagged (not converged) / converged but off by more | - | %.1f %% / %d / %d | >= 95 %% / - / 0 |" % (
             100.0 * within_05 / max(1, len(pairs)), flagged, wrong_conv_05),
         "| joint solves and global searches, median / max | - | %.2f / %.2f s | - |" % (
             med([r["seconds"] for r in rows]), max(r["seconds"] for r in rows)),
         "| the whole phase after the bag (robot fits, solves, refined map, searches), median / max (share of the replay's wall time, median) | - | %.2f / %.2f s (%.0f %%) | <= 10 %% |" % (
             med([r.get("phase_s", r["seconds"]) for r in rows]), max(r.get("phase_s", r["seconds"]) for r in rows), 100 * med(frac)),
         ]
    live = [e for r in rows for e in r.get("mapping", [])]
    if live:  # what rviz showed and the SLAM's term used at the end of the bag
        L.append("| while mapping (end of the bag, before the final fit): sensors within 0.1 m and 1 deg / > 1 m off; filters restarted from the robot's detections / from the live global search; live fits' / searches' share of the wall time (median) | %d of %d / %d; %d / %d restarts; %.0f / %.0f %% | - | - |" % (
            sum(1 for e in live if e[0] <= 0.1 and e[1] <= 1.0), len(live), sum(1 for e in live if e[0] > 1.0),
            sum(r.get("seeds", 0) for r in rows), sum(r.get("search_seeds", 0) for r in rows),
            100 * med([r["live_fit_s"] / r["wall_s"] for r in rows if r["wall_s"] > 0]),
            100 * med([r.get("live_search_s", 0.0) / r["wall_s"] for r in rows if r["wall_s"] > 0])))
    reloc = [t for r in rows for t in r.get("relocations_s", [])]
    maps = [r["map"] for r in rows if r.get("map")]
    if reloc and maps:
        L.append("| global search + fits per sensor placed, median / max (%d sensors; map %.0f x %.0f m at %.2f m cells) | - | %.2f / %.2f s | <= 1 s (30 x 20 m at 0.05 m) |" % (
            len(reloc), med([m[0] for m in maps]), med([m[1] for m in maps]), maps[0][2], med(reloc), max(reloc)))
    L += ["",
         "Claim B (the sensors improve the robot's path) is not measured here: by default (`joint_rounds = 0`) the sensors",
         "are fitted to the refined path and do not move it; `scripts/bench claimb` measures the rounds where they do."]
    if args.no_guess:  # the claim-B note belongs to the refinement section only
        L = L[:L.index("Claim B (the sensors improve the robot's path) is not measured here: by default (`joint_rounds = 0`) the sensors") - 1]
    write_section(tag.replace("ref", "refine"), L, rows)


def claimb(args):
    """Claim B: the sensors' residuals moving the robot's path (`joint_rounds` rounds) against the same rounds
    without them, from the same refined path (the report's slam_without_sensors); paper scenario (the accuracy
    bags) and random buildings at full range (the SLAM benchmark's bags)."""
    tmp = os.path.join(HERE, "bench", "tmp")
    os.makedirs(tmp, exist_ok=True)
    rounds = "[JointRefinement]\njoint_rounds = %d\n" % args.joint_rounds
    cases = [("paper scenario (profile paper)", "paper", args.seeds,
              lambda seed: simulate(os.path.join(tmp, "acc_%d" % seed), seed, ["--scenario", SCENARIO, "--guess-error", "1.5,15"]),
              edited_ini(tmp, "paper", "claimb", "[JointRefinement]\n", rounds)),
             ("random buildings (4 sensors), 30 m range (profile real)", "real", args.building_seeds,
              lambda seed: simulate(os.path.join(tmp, "slam_randombuildings4sensors3_%d" % seed), seed, ["--random-building", "4"]),
              None)]
    rows = []
    for name, profile, seeds, sim_of, ini in cases:
        if ini is None:  # config/real.ini has no [JointRefinement] section: one appended
            ini = os.path.join(tmp, "claimb_%s.ini" % profile)
            with open(os.path.join(HERE, "config", profile + ".ini")) as f, open(ini, "w") as g:
                g.write(f.read() + "\n" + rounds)
        for seed in range(1, seeds + 1):
            rep = replay(sim_of(seed), os.path.join(tmp, "claimb_%s_%d" % (profile, seed)), "proposed", seed,
                         extra=["--config", ini], profile=profile)
            base = replay(sim_of(seed), os.path.join(tmp, "claimb_%s_%d_default" % (profile, seed)), "proposed", seed,
                          profile=profile)
            f = rep["refinement"]
            # No rounds (the refined path was not kept): the sensors did not move the path, counted as not lower.
            ran = "slam_without_sensors" in f
            row = {"case": name, "seed": seed, "ran": ran, "ate": rep["slam"]["ate_rmse_m"],
                   "ate_without": f["slam_without_sensors"]["ate_rmse_m"] if ran else rep["slam"]["ate_rmse_m"],
                   "ate_default": base["slam"]["ate_rmse_m"],
                   "aligned": rep["slam"]["ate_aligned_m"],
                   "aligned_without": (f["slam_without_sensors"] if ran else rep["slam"])["ate_aligned_m"],
                   "worst": max(e[0] for e in sensor_errors(rep)), "worst_default": max(e[0] for e in sensor_errors(base)),
                   "rejected": f.get("joint_rounds", {}).get("rejected", False)}
            rows.append(row)
            print("claimb: %s seed %d: ATE %.4f, without the sensors %.4f, default %.4f (aligned %.4f vs %.4f); worst sensor %.4f (default %.4f)" % (
                name, seed, row["ate"], row["ate_without"], row["ate_default"], row["aligned"], row["aligned_without"],
                row["worst"], row["worst_default"]), flush=True)
    L = ["## Claim B (`scripts/bench claimb`, %s)" % time.strftime("%Y-%m-%d %H:%M"), "",
         "The sensors improve the robot's path? Replays with `[JointRefinement] joint_rounds = %d` (the sensors' residuals" % args.joint_rounds,
         "move the path, in its own problem: loop closures, odometry calibration) against the same rounds from the same",
         "refined path without the sensors' residuals (report.json's `slam_without_sensors`), and the defaults",
         "(`joint_rounds = 0`: the sensors are fitted to the path and do not move it). ATE RMSE over every pose;",
         "aligned: after the SE(2) fit of the path onto the truth (the gauge removed: the map frame is the robot's",
         "first pose, and the whole map turned by a tenth of a degree about it puts sensors 5 m away 1 cm off).", "",
         "| case | seeds | ATE lower with the sensors than without | ATE median with / without / default (m) | aligned ATE lower with the sensors, median with / without (m) | worst sensor closer than with the default | worst sensor median / max, rounds vs default (m) | rounds not run / rejected (map spread) | target |",
         "|---|---|---|---|---|---|---|---|---|"]
    for name, _, seeds, _, _ in cases:
        rs = [r for r in rows if r["case"] == name]
        L.append("| %s | %d | %d of %d | %.4f / %.4f / %.4f | %d of %d, %.4f / %.4f | %d of %d | %.4f / %.4f vs %.4f / %.4f | %d / %d | lower in >= 90 %%, median <= 0.02 m |" % (
            name, seeds, sum(r["ate"] < r["ate_without"] for r in rs), len(rs), med([r["ate"] for r in rs]),
            med([r["ate_without"] for r in rs]), med([r["ate_default"] for r in rs]),
            sum(r["aligned"] < r["aligned_without"] for r in rs), len(rs), med([r["aligned"] for r in rs]),
            med([r["aligned_without"] for r in rs]),
            sum(r["worst"] < r["worst_default"] for r in rs), len(rs), med([r["worst"] for r in rs]), max(r["worst"] for r in rs),
            med([r["worst_default"] for r in rs]), max(r["worst_default"] for r in rs), sum(not r["ran"] for r in rs),
            sum(r["rejected"] for r in rs)))
    write_section("claimb", L, rows)


def map_size(rep_dir):
    """(width m, height m, resolution m) of the map.pgm + map.yaml a replay wrote, or None."""
    try:
        with open(os.path.join(rep_dir, "map.pgm"), "rb") as f:
            words = []
            while len(words) < 3:  # P5, width, height; comment lines skipped
                line = f.readline()
                if not line:
                    raise ValueError("short header")
                if not line.startswith(b"#"):
                    words += line.split()
        w, h = int(words[1]), int(words[2])
        res = float([l.split(":")[1] for l in open(os.path.join(rep_dir, "map.yaml")) if l.startswith("resolution")][0])
        return (w * res, h * res, res)
    except (OSError, ValueError, IndexError):
        return None


# Table I of Hess et al., "Real-Time Loop Closure in 2D LIDAR SLAM" (ICRA 2016): the relations
# metric (Kuemmerle et al. 2009) on the published relations files over the full logs, translational
# m and rotational deg, mean +- std. Its GMapping and graph-mapping rows are Kuemmerle et al.'s
# (Autonomous Robots 27(4), 2009, Table 1: RBPF with 50 particles; graph mapping). Quoted, not
# re-measured here; only the logs this benchmark also has.
PUBLISHED = {  # as printed: m, deg (mean +- std)
    "aces": {"Cartographer": "0.0375 +- 0.0426, 0.373 +- 0.469", "graph mapping": "0.044 +- 0.044, 0.4 +- 0.4",
             "GMapping": "0.060 +- 0.049, 1.2 +- 1.3"},
    "intel": {"Cartographer": "0.0229 +- 0.0239, 0.453 +- 1.335", "graph mapping": "0.031 +- 0.026, 1.3 +- 4.7",
              "GMapping": "0.070 +- 0.083, 3.0 +- 5.3"},
    "freiburg-079": {"Cartographer": "0.0452 +- 0.0354, 0.538 +- 0.718", "graph mapping": "0.056 +- 0.042, 0.6 +- 0.6",
                     "GMapping": "0.061 +- 0.044, 0.6 +- 0.6"},
}
RELATION_FILES = {"intel": "intel", "freiburg-079": "fr079"}  # Enigmatisms/Radish data/<name>.relations.txt


def log_scan_stamps(path):
    """The stamp (ipc_timestamp) of every FLASER / ROBOTLASER1 line of a CARMEN log, in order."""
    out = []
    with (gzip.open(path, "rt") if path.endswith(".gz") else open(path)) as f:
        for line in f:
            w = line.split()
            if w and w[0] == "FLASER":
                out.append(float(w[8 + int(w[1])]))
            elif w and w[0] == "ROBOTLASER1":
                out.append(float(w[-3]))
    return out


def published_relations(args, log_path, name, d, trajectories):
    """The published relations file of this building (Enigmatisms/Radish data/, in --logs) scored on
    the relations whose both stamps are scans of the corrected log: that log keeps a subset of the
    original's scans, restamped by a constant, which the most common stamp difference finds (1 ms
    bins; refused without a clear peak). {label: mapshare_eval's JSON} for each trajectory, or None."""
    short = RELATION_FILES.get(name.replace("-corrected", ""))
    rel_path = short and os.path.join(args.logs, short + ".relations.txt")
    if not rel_path or not os.path.exists(rel_path):
        return None
    stamps = log_scan_stamps(log_path)
    rel = set()
    for line in open(rel_path):
        w = line.split()
        if len(w) >= 2 and not line.startswith("#"):
            rel.update((float(w[0]), float(w[1])))
    srt = sorted(stamps)

    def nearest(t):
        i = bisect.bisect_left(srt, t)
        return min((srt[j] for j in (i - 1, i) if 0 <= j < len(srt)), key=lambda v: abs(v - t))

    hist = {}
    for r_ in sorted(rel)[:300]:  # enough for the peak
        for s_ in stamps:
            k = round(r_ - s_, 3)
            hist[k] = hist.get(k, 0) + 1
    peaks = sorted(hist.items(), key=lambda kv: -kv[1])
    best = peaks[0]
    rivals = [c for k, c in peaks[1:50] if abs(k - best[0]) > 0.0015]
    if best[1] < 10 or (rivals and best[1] < 3 * rivals[0]):
        print("%s: %s shares no stamps with the log (best offset %.3f s: %d stamps)" % (name, rel_path, best[0], best[1]))
        return None
    diffs = [r_ - nearest(r_ - best[0]) for r_ in rel]
    offset = statistics.median(x for x in diffs if abs(x - best[0]) < 0.0015)
    gt_stamps = [float(l.split()[0]) for l in open(d + "/ground_truth.tum") if l.strip() and not l.startswith("#")]
    if len(gt_stamps) != len(stamps):
        print("%s: %d scans in the log, %d in the import: published relations not scored" % (name, len(stamps), len(gt_stamps)))
        return None
    to_log = {round(t, 6): s_ + offset for t, s_ in zip(gt_stamps, stamps)}
    out = {}
    for label, traj in trajectories.items():
        moved = d + "/published_%s.tum" % label
        with open(moved, "w") as f:
            for l in open(traj):
                w = l.split()
                if len(w) == 8 and round(float(w[0]), 6) in to_log:
                    f.write("%.6f %s\n" % (to_log[round(float(w[0]), 6)], " ".join(w[1:])))
        js = d + "/published_%s.json" % label
        if subprocess.run([os.path.join(BIN, "mapshare_eval"), "--trajectory", moved, "--relations", rel_path,
                           "--tolerance", "0.002", "--json", js], stdout=subprocess.DEVNULL).returncode != 0:
            return None  # no relation on the log's scans (mapshare_eval said why)
        out[label] = json.load(open(js))
    out["offset_s"] = offset
    out["file"] = os.path.basename(rel_path)
    return out


def scan_consistency(bag_path, trajectories, max_revisits=3000, reach=20.0, gate=0.5):
    """How well each trajectory (TUM files, the first one choosing the revisits) lays the robot's own
    scans onto each other, with no ground truth: for a pair of scans, every 3rd point of the later one
    moved into the earlier one's frame by the trajectory's relative pose, its distance to the nearest
    point of the earlier scan (those within `gate`), the pair's median. Pairs: consecutive scans, and
    revisits (10 or more scans apart, within 2 m and 45 deg by the first trajectory; at most
    `max_revisits`, drawn with a fixed seed); a pair is kept when every trajectory has both stamps and
    more than 20 points within the gate. Returns per trajectory {consecutive, revisits: median of the
    pairs' medians (m)}, the pair counts and, per kind, how many pairs each trajectory fits best; None
    without the rosbag module."""
    try:
        import rosbag
    except ImportError:
        return None
    import random

    def load(path):
        out = {}
        for line in open(path):
            if line.startswith("#") or not line.strip():
                continue
            v = [float(x) for x in line.split()]
            out[round(v[0], 3)] = (v[1], v[2], 2.0 * math.atan2(v[6], v[7]))
        return out
    T = [load(t) for t in trajectories]
    off = (0.0, 0.0, 0.0)
    scans = []
    with rosbag.Bag(bag_path) as b:
        for topic, msg, _ in b.read_messages(topics=["/tf_static", "/scan"]):
            if topic == "/tf_static":
                for tr in msg.transforms:  # the import's one static transform: base_link -> laser
                    q = tr.transform.rotation
                    off = (tr.transform.translation.x, tr.transform.translation.y, 2.0 * math.atan2(q.z, q.w))
                continue
            c, s = math.cos(off[2]), math.sin(off[2])
            pts = []
            for i, r in enumerate(msg.ranges):
                if msg.range_min <= r < min(msg.range_max, reach):
                    a = msg.angle_min + i * msg.angle_increment
                    x, y = r * math.cos(a), r * math.sin(a)
                    pts.append((off[0] + c * x - s * y, off[1] + s * x + c * y))
            scans.append((round(msg.header.stamp.to_sec(), 3), pts))

    def grid(pts):
        g = {}
        for q in pts:
            g.setdefault((math.floor(q[0] / gate), math.floor(q[1] / gate)), []).append(q)
        return g

    def nearest(g, q):
        i, j, best = math.floor(q[0] / gate), math.floor(q[1] / gate), gate * gate
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for p in g.get((i + di, j + dj), ()):
                    best = min(best, (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2)
        return math.sqrt(best) if best < gate * gate else None

    def pair_medians(i, j):
        ta, tb = scans[i][0], scans[j][0]
        if not all(ta in t and tb in t for t in T):
            return None
        g, meds = grid(scans[i][1]), []
        for t in T:
            a, b = t[ta], t[tb]
            ca, sa = math.cos(a[2]), math.sin(a[2])
            dx, dy = b[0] - a[0], b[1] - a[1]
            rx, ry, rth = ca * dx + sa * dy, -sa * dx + ca * dy, b[2] - a[2]
            c, s = math.cos(rth), math.sin(rth)
            d = [nearest(g, (rx + c * p[0] - s * p[1], ry + s * p[0] + c * p[1])) for p in scans[j][1][::3]]
            d = sorted(x for x in d if x is not None)
            if len(d) <= 20:
                return None
            meds.append(d[len(d) // 2])
        return meds
    first = T[0]
    revisits = []
    for i in range(len(scans)):
        a = first.get(scans[i][0])
        if not a:
            continue
        for j in range(i + 10, len(scans)):
            b = first.get(scans[j][0])
            if b and math.hypot(a[0] - b[0], a[1] - b[1]) < 2.0 and abs(math.remainder(a[2] - b[2], 2 * math.pi)) < math.radians(45):
                revisits.append((i, j))
    if len(revisits) > max_revisits:
        revisits = random.Random(1).sample(revisits, max_revisits)
    out = {"trajectories": trajectories}
    for kind, pairs in (("consecutive", [(k, k + 1) for k in range(len(scans) - 1)]), ("revisits", revisits)):
        per = [m for m in (pair_medians(i, j) for i, j in pairs) if m]
        out[kind + "_pairs"] = len(per)
        out[kind] = [statistics.median(m[n] for m in per) if per else None for n in range(len(T))]
        out[kind + "_best"] = [sum(1 for m in per if m[n] == min(m)) for n in range(len(T))]
    return out


def reallogs(args):
    """Real recordings: every CARMEN log in --logs (e.g. acschaefer/ple data/carmen/*-corrected.log.gz),
    imported with the robot's own odometry (mapshare_import's default; a synthesised drifting one where
    the log keeps none) and again with the synthesised one (seed 1), replayed with the defaults
    (profile real), scored with mapshare_eval against the corrected trajectory (ATE and relations
    drawn from it). MIT logs (CSAIL, the infinite corridor) are skipped: kept for an independent check."""
    tmp = os.path.join(HERE, "bench", "tmp", "logs")
    os.makedirs(tmp, exist_ok=True)

    def replay_log(d, name, tag):
        # Several replay seeds: one run of an RBPF on a real log can be lucky or not (a loop closed
        # or missed); the table gives the median run and the range.
        runs = []
        for seed in range(1, args.seeds + 1):
            rep_dir = d + "/rep" + ("" if seed == 1 else "_%d" % seed)
            rss = run([os.path.join(BIN, "mapshare_replay"), "--bag", d + "/log.bag", "--out", rep_dir, "--quiet",
                       "--no-figures", "--seed", str(seed), "--ground-truth-trajectory", d + "/ground_truth.tum"]
                      + (["--max-range", str(args.max_range)] if args.max_range else []))
            rep = json.load(open(rep_dir + "/report.json"))
            ev = {}
            for what, traj in (("slam", rep_dir + "/trajectory.tum"), ("odometry", d + "/odometry.tum")):
                out_json = d + "/eval_%s%s.json" % (what, "" if seed == 1 else "_%d" % seed)
                run([os.path.join(BIN, "mapshare_eval"), "--trajectory", traj, "--ground-truth", d + "/ground_truth.tum",
                     "--tolerance", "0.001", "--json", out_json])
                ev[what] = json.load(open(out_json))
            f_ = rep["refinement"]
            runs.append({"seed": seed, "scans": rep["timing"]["scans"], "bag_s": rep["timing"]["bag_s"],
                         "rt": rep["timing"]["realtime_factor"], "rss_mib": rss / 1024.0, "eval": ev,
                         "ate_before_refine": f_["slam_before"]["ate_rmse_m"] if f_.get("ran") else None,
                         "loop_search": f_.get("loop_search"), "path_rejected": f_.get("path_rejected"),
                         "path_from_loops": f_.get("path_from_loops")})
            print("%s (%s) seed %d: ATE %.3f m (odometry %.3f), relations %.3f m / %.2f deg, %.1fx real time" % (
                name, tag, seed, ev["slam"]["ate_rmse_m"], ev["odometry"]["ate_rmse_m"],
                ev["slam"]["relations_trans_m"], ev["slam"]["relations_rot_deg"], runs[-1]["rt"]), flush=True)
        order = sorted(runs, key=lambda r: r["eval"]["slam"]["relations_trans_m"])
        row = dict(order[len(order) // 2])  # the median run (by relations)
        row["log"] = name
        row["relations_range_m"] = [order[0]["eval"]["slam"]["relations_trans_m"], order[-1]["eval"]["slam"]["relations_trans_m"]]
        row["seeds"] = [r["seed"] for r in runs]
        row["local_range_m"] = [min(r["eval"]["slam"]["local_relations_trans_m"] for r in runs),
                                max(r["eval"]["slam"]["local_relations_trans_m"] for r in runs)]
        row["runs"] = [{"seed": r["seed"], "relations_m": r["eval"]["slam"]["relations_trans_m"],
                        "local_relations_m": r["eval"]["slam"]["local_relations_trans_m"],
                        "relations_deg": r["eval"]["slam"]["relations_rot_deg"], "ate_m": r["eval"]["slam"]["ate_rmse_m"],
                        "rt": r["rt"]} for r in runs]
        return row

    rows = []
    for f in sorted(os.listdir(args.logs)):
        if not (f.endswith(".log") or f.endswith(".log.gz") or f.endswith(".clf")):
            continue
        if any(k in f.lower() for k in ("csail", "mit", "infinite-corridor")):  # MIT, any building
            print("skipping %s (kept for an independent check)" % f)
            continue
        name = f.split(".")[0]
        d = os.path.join(tmp, name)
        out = subprocess.run([os.path.join(BIN, "mapshare_import"), "--carmen", os.path.join(args.logs, f), "--out", d,
                              "--seed", "1"], check=True, capture_output=True, text=True).stdout
        row = replay_log(d, name, "own odometry")
        row["odometry_source"] = "own" if "own odometry" in out else "synthesised"
        rep_dir = d + "/rep" + ("" if row["seed"] == 1 else "_%d" % row["seed"])
        row["published"] = published_relations(args, os.path.join(args.logs, f), name, d, {
            "slam": rep_dir + "/trajectory.tum", "reference": d + "/ground_truth.tum"})
        row["consistency"] = scan_consistency(d + "/log.bag", [d + "/ground_truth.tum", rep_dir + "/trajectory.tum"])
        if row["odometry_source"] == "own":
            ds = d + "_synthetic"
            run([os.path.join(BIN, "mapshare_import"), "--carmen", os.path.join(args.logs, f), "--out", ds,
                 "--seed", "1", "--odometry", "synthetic"])
            row["synthetic"] = replay_log(ds, name, "synthesised odometry")
        rows.append(row)
    L = ["## Real recordings (`scripts/bench reallogs --logs DIR`, %s)" % time.strftime("%Y-%m-%d %H:%M"), "",
         "CARMEN logs of the SLAM benchmarks (github.com/acschaefer/ple, data/carmen/*-corrected.log.gz), imported by",
         "`mapshare_import` with the robot's own wheel odometry (these GMapping outputs keep it, re-anchored at each",
         "scan; orebro's does not: a synthesised drifting one there, 1.5 % scale, 0.8 deg/m, seed 1), replayed with",
         "the defaults (profile real: each scan's range_max capped at %s), scored by `mapshare_eval` against the" % (
             "%g m" % args.max_range if args.max_range else "30 m"),
         "corrected trajectory, two ways. *Relations*: each pose with the next 10 + 2000 random pairs of poses",
         "anywhere, so the drift over the whole building counts (and the corrected trajectory's own errors, which",
         "are of the same order: below). *Local relations*: every pair of poses within 2 m of each other in the",
         "truth, consecutive or revisited (at most 20000 drawn), like the published relations files (intel's",
         "longest relation is 2.1 m, freiburg-079's 2.9 m): the map's local consistency wherever the robot passed.",
         "Neither is the published files' own set, so neither is strictly comparable with published tables.",
         "Each log is replayed with seeds 1..%d (`--seeds`); a row is the median run by relations, with the range over" % args.seeds,
         "the seeds. The last column: the same log with the synthesised odometry instead (`mapshare_import --odometry",
         "synthetic`, what this table used before 2026-12-19), its median relations and their range.", "",
         "Loop search: keyframe pairs searched / matches / kept by its pose graph / of them loops the SLAM's path missed,",
         "and its time; `rejected` when the map-spread guard kept the SLAM's path, `graph's kept` when it kept",
         "the loop search's graph's path (the refined one spread the map more).", "",
         "| log | scans | odometry | ATE m (aligned) | relations m (range over seeds) | relations deg | local relations m (range), deg | odometry alone: ATE m / relations m, deg | ATE before refinement m | loop search | real-time | peak MiB | synthesised odometry: relations m (range), deg; local m, deg |",
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s_, o_ = r["eval"]["slam"], r["eval"]["odometry"]
        ls = r.get("loop_search")
        loops = ("%d / %d / %d / %d, %.2f s" % (ls["searched"], ls["matches"], ls["closures"], ls["missed"], ls["seconds"])
                 if ls else "-") + (("; refined rejected, graph's kept" if r.get("path_from_loops") else "; rejected")
                                   if r.get("path_rejected") else "")
        sy = r.get("synthetic")
        syn = ("%.3f (%.3f .. %.3f), %.2f; %.3f, %.2f" % (
            sy["eval"]["slam"]["relations_trans_m"], sy["relations_range_m"][0], sy["relations_range_m"][1],
            sy["eval"]["slam"]["relations_rot_deg"], sy["eval"]["slam"]["local_relations_trans_m"],
            sy["eval"]["slam"]["local_relations_rot_deg"]) if sy else "-")
        L.append("| %s | %d | %s | %.3f (%.3f) | %.3f +- %.3f (%.3f .. %.3f) | %.2f +- %.2f | %.3f (%.3f .. %.3f), %.2f | %.3f / %.3f, %.2f | %s | %s | %.1fx | %.0f | %s |" % (
            r["log"], r["scans"], r.get("odometry_source", "synthesised"), s_["ate_rmse_m"], s_["ate_aligned_rmse_m"], s_["relations_trans_m"], s_["relations_trans_std_m"],
            r["relations_range_m"][0], r["relations_range_m"][1],
            s_["relations_rot_deg"], s_["relations_rot_std_deg"], s_["local_relations_trans_m"], r["local_range_m"][0],
            r["local_range_m"][1], s_["local_relations_rot_deg"], o_["ate_rmse_m"], o_["relations_trans_m"], o_["relations_rot_deg"],
            "%.3f" % r["ate_before_refine"] if r["ate_before_refine"] is not None else "-", loops, r["rt"], r["rss_mib"],
            syn))
    met = lambda e, p: e[p + "relations_trans_m"] <= 0.05 and e[p + "relations_rot_deg"] <= 1.0
    L += ["", "Target (SLAM issue): relations <= 0.05 m and <= 1.0 deg on each log (GMapping-class). Met on relations: %s;"
          " on local relations: %s; missed on local relations: %s." % (
              ", ".join(r["log"] for r in rows if met(r["eval"]["slam"], "")) or "none",
              ", ".join(r["log"] for r in rows if met(r["eval"]["slam"], "local_")) or "none",
              ", ".join(r["log"] for r in rows if not met(r["eval"]["slam"], "local_")) or "none")]
    cons = [r for r in rows if r.get("consistency")]
    if cons:
        L += ["", "How well each trajectory lays the robot's own scans onto each other, no truth needed (`scan_consistency` in",
              "scripts/mapshare_bench.py): for a pair of scans, every 3rd point of one moved into the other's frame by the",
              "trajectory's relative pose, its distance to the nearest point of the other (within 0.5 m), the pair's",
              "median; the table gives the median over the pairs, and in how many pairs each trajectory is the lower.",
              "Consecutive scans, and revisits (10 or more scans apart, within 2 m and 45 deg in the corrected trajectory;",
              "at most 3000). The distance cannot reach 0 (two scans sample a wall at different points): it compares",
              "trajectories on one log, not logs. Where this package's path lays the scans as well as the corrected",
              "trajectory or better, the relations against that trajectory measure its errors as much as the SLAM's:", "",
              "| log | consecutive pairs | corrected trajectory m | this package m (median run) | lower in (corrected / this package) | revisit pairs | corrected m | this package m | lower in |",
              "|---|---|---|---|---|---|---|---|---|"]
        for r in cons:
            c = r["consistency"]
            fmt = lambda v: "%.4f" % v if v is not None else "-"
            L.append("| %s | %d | %s | %s | %d / %d | %d | %s | %s | %d / %d |" % (
                r["log"], c["consecutive_pairs"], fmt(c["consecutive"][0]), fmt(c["consecutive"][1]),
                c["consecutive_best"][0], c["consecutive_best"][1], c["revisits_pairs"], fmt(c["revisits"][0]),
                fmt(c["revisits"][1]), c["revisits_best"][0], c["revisits_best"][1]))
    pub = [r for r in rows if r.get("published")]
    if pub:
        L += ["", "The published relations files themselves (github.com/Enigmatisms/Radish data/, put in the logs folder): only",
              "their relations whose both stamps are scans of the corrected log can be scored (it keeps a subset of the",
              "original's scans, its stamps shifted by a constant found from them); the corrected trajectory, which the",
              "tables above take as the truth, scored on the same relations:", "",
              "| log | relations file | relations scored | SLAM (median run): m, deg | the corrected trajectory: m, deg |",
              "|---|---|---|---|---|"]
        for r in pub:
            a, b = r["published"]["slam"], r["published"]["reference"]
            L.append("| %s | %s | %d of %d | %.3f +- %.3f, %.2f +- %.2f | %.3f +- %.3f, %.2f +- %.2f |" % (
                r["log"], r["published"]["file"], a["relations_used"], a["relations_total"], a["relations_trans_m"],
                a["relations_trans_std_m"], a["relations_rot_deg"], a["relations_rot_std_deg"], b["relations_trans_m"],
                b["relations_trans_std_m"], b["relations_rot_deg"], b["relations_rot_std_deg"]))
    L += ["", "Published figures on the same buildings (the full logs and the published relations files; quoted from Table I of",
          "Hess et al., ICRA 2016, whose GMapping and graph-mapping rows are Kuemmerle et al., Autonomous Robots 2009;",
          "not re-measured here), beside this package's local relations (median run):", "",
          "| log | Cartographer m, deg | graph mapping m, deg | GMapping m, deg | this package, local relations m, deg |",
          "|---|---|---|---|---|"]
    for r in rows:
        p_ = PUBLISHED.get(r["log"].replace("-corrected", ""))
        if p_:
            e = r["eval"]["slam"]
            L.append("| %s | %s | %.3f, %.2f |" % (r["log"], " | ".join(
                p_[k] for k in ("Cartographer", "graph mapping", "GMapping")),
                e["local_relations_trans_m"], e["local_relations_rot_deg"]))
    write_section("reallogs", L, rows)


def experiments(args):
    tmp = os.path.join(HERE, "bench", "tmp")
    os.makedirs(tmp, exist_ok=True)
    modes = ["proposed", "count_only", "none"]
    rows = {m: [] for m in modes}
    for seed in range(1, args.seeds + 1):
        sim = simulate(os.path.join(tmp, "exp_%d" % seed), seed, ["--scenario", SCENARIO])
        for m in modes:
            rep = replay(sim, os.path.join(tmp, "exp_%d_%s" % (seed, m)), m, seed)
            per_cmp = [c for s in rep["sensors"] for c in s.get("matched_per_comparison", [])]
            rows[m].append({"seed": seed, "ate": rep["slam"]["ate_rmse_m"], "loop": rep["slam"]["final_xy_m"],
                            "matched_mean": statistics.mean(per_cmp) if per_cmp else 0.0,
                            "errors": sensor_errors(rep)})
        print("experiments seed %d done" % seed, flush=True)
    L = ["# The paper's experiments A/B/C (%d seeds per mode, paper scenario with people)" % args.seeds, "",
         "Written by `scripts/experiments` on %s. A: corresponding (matched) points per comparison;" % time.strftime("%Y-%m-%d %H:%M"),
         "B: robot SLAM error and loop-closure error; C: sensor pose errors. Medians over seeds.", "",
         "| mode | A: matched points per comparison | B: ATE RMSE m | B: loop-closure m | C: sensor xy m (median / p90) | C: sensor yaw deg (median / p90) |",
         "|---|---|---|---|---|---|"]
    for m in modes:
        r = rows[m]
        xy = sorted(e[0] for x in r for e in x["errors"])
        yaw = sorted(e[1] for x in r for e in x["errors"])
        L.append("| %s | %.0f | %.3f | %.3f | %.3f / %.3f | %.2f / %.2f |" % (
            m, med([x["matched_mean"] for x in r]), med([x["ate"] for x in r]), med([x["loop"] for x in r]),
            med(xy), xy[int(0.9 * (len(xy) - 1))], med(yaw), yaw[int(0.9 * (len(yaw) - 1))]))
    wins = sum(1 for a, b in zip(rows["proposed"], rows["none"]) if a["ate"] < b["ate"])
    wins_c = sum(1 for a, b in zip(rows["proposed"], rows["count_only"]) if a["ate"] < b["ate"])
    L += ["", "proposed has a lower ATE than none in %d of %d seeds, than count_only in %d of %d." % (wins, args.seeds, wins_c, args.seeds)]
    with open(os.path.join(HERE, "bench", "experiments.md"), "w") as f:
        f.write("\n".join(L) + "\n")
    with open(os.path.join(HERE, "bench", "experiments.json"), "w") as f:
        json.dump(rows, f, indent=1)
    print("\n".join(L))

VIEWS = os.path.join(HERE, "config", "scenarios", "views.yaml")
VIEW_NAMES = {0: "plain corridor", 1: "room, through its door", 2: "sparse (pillar)", 3: "beside the path", 4: "clock 80 ms ahead"}


def views(args):
    """The views scenario (no guesses) over seeds, with and without the robot's detections."""
    from concurrent.futures import ThreadPoolExecutor
    tmp = os.path.join(HERE, "bench", "tmp")
    os.makedirs(tmp, exist_ok=True)
    truth_clock = {4: 0.08}

    def one(job):
        seed, robot = job
        sim = os.path.join(tmp, "views_%d" % seed)
        out = os.path.join(tmp, "views_%d_%s" % (seed, "robot" if robot else "static"))
        rep = replay(sim, out, "proposed", seed, profile="real", extra=[] if robot else ["--no-robot-detection"])
        fits = {x["id"]: x["robot"] for x in rep["refinement"].get("sensors", [])}
        rows = []
        for x in rep["sensors"]:
            f = fits.get(x["id"], {})
            rows.append({"id": x["id"], "xy": x["error"]["xy_m"], "yaw": x["error"]["yaw_deg"], "state": x["state"],
                         "clock": f.get("clock_offset_s") if f.get("fit") else None})
        print("views seed %d %s: %s, ATE %.3f" % (seed, "robot" if robot else "static",
              " ".join("%.3f/%s" % (r["xy"], r["state"][:4]) for r in rows), rep["slam"]["ate_rmse_m"]), flush=True)
        return {"seed": seed, "robot": robot, "sensors": rows, "ate": rep["slam"]["ate_rmse_m"],
                "refine_s": phase_s(rep["refinement"]), "wall_s": rep["timing"]["wall_s"]}

    jobs = [(s, r) for s in range(1, args.seeds + 1) for r in (True, False)]
    with ThreadPoolExecutor(max_workers=2) as ex:  # each bag once, before its two replays
        list(ex.map(lambda seed: simulate(os.path.join(tmp, "views_%d" % seed), seed, ["--scenario", VIEWS]),
                    range(1, args.seeds + 1)))
        res = list(ex.map(one, jobs))
    L = ["## Hard views, no initial guess (`scripts/bench views`, %d seeds of config/scenarios/views.yaml, profile real)" % args.seeds, "",
         "Per view: sensors `converged` within 0.05 m / 0.5 deg, `converged` but farther (wrong), and flagged",
         "(ambiguous / unobservable / inconsistent); median error of the converged ones. The robot's SLAM error bounds",
         "every sensor: its ATE (refined) is given per mode.", "",
         "| view | with the robot's detections: right / wrong / flagged | median error (m) | without: right / wrong / flagged | median error (m) |",
         "|---|---|---|---|---|"]
    for sid, name in VIEW_NAMES.items():
        cells = []
        for robot in (True, False):
            ss = [x for r in res if r["robot"] == robot for x in r["sensors"] if x["id"] == sid]
            conv = [x for x in ss if x["state"] == "converged"]
            right = sum(1 for x in conv if x["xy"] <= 0.05 and x["yaw"] <= 0.5)
            cells += ["%d / %d / %d" % (right, len(conv) - right, len(ss) - len(conv)),
                      "%.3f" % med([x["xy"] for x in conv]) if conv else "-"]
        L.append("| %d: %s | %s |" % (sid, name, " | ".join(cells)))
    for robot in (True, False):
        rr = [r for r in res if r["robot"] == robot]
        conv = [x for r in rr for x in r["sensors"] if x["state"] == "converged"]
        L += ["", "%s: ATE median %.3f m (max %.3f); sensors converged within 0.05 m / 0.5 deg %d of %d, within 0.10 m %d; "
              "converged farther than 0.2 m: %d; the phase after the bag (robot fits, refinement, searches) %.2f s median (%.0f %% of the replay)." % (
                  "With the detections" if robot else "Without them (`--no-robot-detection`)",
                  med([r["ate"] for r in rr]), max(r["ate"] for r in rr),
                  sum(1 for x in conv if x["xy"] <= 0.05 and x["yaw"] <= 0.5), sum(len(r["sensors"]) for r in rr),
                  sum(1 for x in conv if x["xy"] <= 0.10), sum(1 for x in conv if x["xy"] > 0.2),
                  med([r["refine_s"] for r in rr]), 100 * med([r["refine_s"] / r["wall_s"] for r in rr]))]
    clocks = [x["clock"] - truth_clock.get(x["id"], 0.0) for r in res if r["robot"] for x in r["sensors"] if x["clock"] is not None]
    c4 = [x["clock"] for r in res if r["robot"] for x in r["sensors"] if x["id"] == 4 and x["clock"] is not None]
    if clocks:
        L += ["", "Clock offsets (with the detections): sensor 4 (80 ms ahead) estimated %s s; over every fitted sensor the error's median |e| %.3f s, max %.3f s." % (
            ", ".join("%.3f" % c for c in c4), med([abs(c) for c in clocks]), max(abs(c) for c in clocks))]
    with open(os.path.join(HERE, "bench", "views.md"), "w") as f:
        f.write("\n".join(L) + "\n")
    with open(os.path.join(HERE, "bench", "views.json"), "w") as f:
        json.dump(res, f, indent=1)
    print("\n".join(L))


def crowd(args):
    """A building full of sensors: random buildings with 100 sensors (1445 s, 560 m of path), profile
    real, the defaults, --seeds of them (seed 1 is where the restarts along a corridor were measured, seed 2
    the starts carried with the path and the count along a corridor; seed 3 neither)."""
    tmp = os.path.join(HERE, "bench", "tmp")
    os.makedirs(tmp, exist_ok=True)
    res = []
    for seed in range(1, args.seeds + 1):
        sim = simulate(os.path.join(tmp, "crowd_%d" % seed), seed,
                       ["--random-building", "100", "--robot-rate", "10", "--sensor-rate", "2"])
        rep = replay(sim, os.path.join(tmp, "crowd_%d_rep" % seed), "proposed", 1, profile="real")
        rows = [{"id": x["id"], "xy": x["error"]["xy_m"], "yaw": x["error"]["yaw_deg"], "state": x["state"],
                 "local_xy": x.get("local_error", {}).get("xy_m")} for x in rep["sensors"]]
        conv = [x for x in rows if x["state"] == "converged"]
        r = {"seed": seed, "sensors": rows, "ate": rep["slam"]["ate_rmse_m"], "wall_s": rep["timing"]["wall_s"],
             "bag_s": rep["timing"]["bag_s"], "phase_s": phase_s(rep["refinement"]), "rss": rep["_peak_rss_mib"],
             "within_03": sum(1 for x in conv if x["xy"] <= 0.03 and x["yaw"] <= 0.5),
             "within_05": sum(1 for x in conv if x["xy"] <= 0.05 and x["yaw"] <= 0.5),
             "wrong_03": sum(1 for x in conv if x["xy"] > 0.03 or x["yaw"] > 0.5),
             "wrong_10": sum(1 for x in conv if x["xy"] > 0.10 or x["yaw"] > 1.0),
             "local_03": sum(1 for x in conv if x["local_xy"] is not None and x["local_xy"] <= 0.03),
             "local_wrong_05": sorted("%d: %.2f" % (x["id"], x["local_xy"]) for x in conv
                                      if x["local_xy"] is not None and x["local_xy"] > 0.05),
             "flagged": sorted("%d %s %.3f m" % (x["id"], x["state"], x["xy"]) for x in rows if x["state"] != "converged")}
        print("crowd seed %d: ATE %.3f, converged within 0.03 m %d, farther %d, flagged %s, %.1fx" % (
            seed, r["ate"], r["within_03"], r["wrong_03"], r["flagged"], r["bag_s"] / r["wall_s"]), flush=True)
        res.append(r)
    L = ["## A building full of sensors (`scripts/bench crowd`, %s)" % time.strftime("%Y-%m-%d %H:%M"), "",
         "`mapshare_simulate --random-building 100 --robot-rate 10 --sensor-rate 2` (100 sensors, 4 people, guesses up to",
         "1 m / 10 deg), replayed with the defaults (profile real). Right: `converged` within the bound; wrong: `converged`",
         "farther; flagged: any other state (with its error); in the map around it: after fitting the SLAM path",
         "within the sensor's range onto the truth (report.json local_error). Seed 1 is where the restarts along a",
         "corridor (`restart_shift`) were measured, seed 2 where the starts carried with the refined path and the count",
         "along a corridor were; seed 3 and later are data none of them was tuned on.", "",
         "| seed | robot ATE m | converged within 0.03 m / 0.5 deg | within 0.05 m / 0.5 deg | converged farther than 0.03 m / 0.5 deg; than 0.1 m / 1 deg | in the map around them: within 0.03 m; converged farther than 0.05 m (id: m) | flagged | the phase after the bag s | real-time | peak MiB |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res:
        L.append("| %d | %.3f | %d of 100 | %d | %d; %d | %d; %s | %s | %.1f | %.1fx | %.0f |" % (
            r["seed"], r["ate"], r["within_03"], r["within_05"], r["wrong_03"], r["wrong_10"],
            r["local_03"], ", ".join(r["local_wrong_05"]) or "none", ", ".join(r["flagged"]) or "none", r["phase_s"], r["bag_s"] / r["wall_s"], r["rss"]))
    write_section("crowd", L, res)


HARD_VIEWS = ["ordinary", "plain_corridor", "room", "sparse", "low_mount", "clock_80ms"]


FIXED_LOGS = ("intel", "freiburg-079", "freiburg-101")  # the relations benchmark's classic three


def fixedlogs(args):
    """Fixed sensors in real buildings: mapshare_simulate --from-log on the imported corrected logs of
    intel, freiburg-079 and freiburg-101 (6 URG-04LX sensors mounted on their walls, seeds 1..N: the
    mounts, guesses and noise differ), replayed with the defaults (profile real)."""
    from concurrent.futures import ThreadPoolExecutor
    tmp = os.path.join(HERE, "bench", "tmp", "logs")
    os.makedirs(tmp, exist_ok=True)
    jobs = []
    for name in FIXED_LOGS:
        f = next((x for x in sorted(os.listdir(args.logs)) if x.startswith(name + "-corrected")), None)
        if f is None:
            sys.exit("fixedlogs: no %s-corrected log in %s (acschaefer/ple data/carmen)" % (name, args.logs))
        d = os.path.join(tmp, name + "-corrected")
        if not os.path.exists(os.path.join(d, "ground_truth.tum")):
            run([os.path.join(BIN, "mapshare_import"), "--carmen", os.path.join(args.logs, f), "--out", d, "--seed", "1"])
        jobs += [(name, d, seed) for seed in range(1, args.seeds + 1)]

    def one(job):
        name, d, seed = job
        sim = os.path.join(d, "fixed%s_%d" % ("_noguess" if args.no_guess else "", seed))
        if not os.path.exists(os.path.join(sim, "scenario.bag")):
            run([os.path.join(BIN, "mapshare_simulate"), "--from-log", d, "--out", sim, "--seed", str(seed)]
                + (["--no-guess"] if args.no_guess else []))
        rep = replay(sim, sim + "_rep", "proposed", seed, profile="real")
        truth = ground_truth_views(os.path.join(sim, "ground_truth.yaml"))
        fits = {x["id"]: x for x in rep["refinement"].get("sensors", [])}
        rows = [{"id": x["id"], "view": truth[x["id"]][0], "state": x["state"], "xy": x["error"]["xy_m"],
                 "yaw": x["error"]["yaw_deg"], "local_xy": x.get("local_error", {}).get("xy_m"),
                 "local_yaw": x.get("local_error", {}).get("yaw_deg"),
                 "aligned_xy": x.get("aligned_error", {}).get("xy_m"), "aligned_yaw": x.get("aligned_error", {}).get("yaw_deg"),
                 "detections": fits.get(x["id"], {}).get("robot", {}).get("detections", 0)} for x in rep["sensors"]]
        print("%s seed %d: %s, ATE %.3f" % (name, seed, " ".join(
            "%.3f(%s)/%s" % (r["xy"], "%.3f" % r["local_xy"] if r["local_xy"] is not None else "-", r["state"][:4])
            for r in rows), rep["slam"]["ate_rmse_m"]), flush=True)
        ev_json = sim + "_rep/eval.json"
        run([os.path.join(BIN, "mapshare_eval"), "--trajectory", sim + "_rep/trajectory.tum", "--ground-truth",
             os.path.join(sim, "ground_truth.tum"), "--tolerance", "0.001", "--json", ev_json])
        return {"log": name, "seed": seed, "sensors": rows, "ate": rep["slam"]["ate_rmse_m"],
                "ate_aligned": json.load(open(ev_json))["ate_aligned_rmse_m"],
                "rt": rep["timing"]["realtime_factor"], "refine_s": phase_s(rep["refinement"]),
                "wall_s": rep["timing"]["wall_s"]}

    with ThreadPoolExecutor(max_workers=2) as ex:
        res = list(ex.map(one, jobs))
    suffix = "_noguess" if args.no_guess else ""
    with open(os.path.join(HERE, "bench", "fixedlogs%s.json" % suffix), "w") as f:
        json.dump(res, f, indent=1)
    ok = lambda xy, yaw, tx, tyaw: xy is not None and xy <= tx and yaw <= tyaw
    L = ["## Fixed sensors in real buildings (`scripts/bench fixedlogs%s`, %s)" % (" --no-guess" if args.no_guess else "", time.strftime("%Y-%m-%d %H:%M")), "",
         "`mapshare_simulate --from-log` on the corrected CARMEN logs of %s (imported as in the real-log" % ", ".join(FIXED_LOGS),
         "benchmark): the building's structure from the log's scans at the corrected trajectory, 6 URG-04LX sensors",
         "mounted on its walls facing open space where the robot's path passes in view, their scans ray-cast at 10 Hz",
         "with the robot's body in view; the robot keeps its real scans and its own wheel odometry (from 2026-12-19;",
         "synthesised drifting odometry before; freiburg-079's wheels count a reversal forwards for 25 scans: bench/reallogs.md). %s Seeds 1..%d" % (
             "No initial guess." if args.no_guess else "Initial guesses up to 1 m / 10 deg off.", args.seeds),
         "(mounts, guesses, noise differ). Replayed with the defaults. Error: against the truth in the corrected",
         "trajectory's frame (the robot's first pose); aligned: after fitting the whole SLAM path onto the truth (SE(2), the",
         "gauge removed, as the aligned ATE); in the map around it: after fitting the SLAM path within the sensor's 5 m",
         "onto the truth (what the calibration is worth where it is used when the robot's map as a whole is bent).", "",
         "| log | seed | robot ATE m (aligned) | sensors converged | error m, median / max (converged) | aligned | in the map around it | within 0.03 m / 0.5 deg: absolute, aligned, around it | flagged (state) | real-time |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    def medmax(xs, key):
        v = [x[key] for x in xs if x.get(key) is not None]
        return "%.3f / %.3f" % (med(v), max(v)) if v else "-"

    for r in res:
        conv = [x for x in r["sensors"] if x["state"] == "converged"]
        L.append("| %s | %d | %.3f (%s) | %d of %d | %s | %s | %s | %d, %d, %d | %s | %.1fx |" % (
            r["log"], r["seed"], r["ate"], "%.3f" % r["ate_aligned"] if r.get("ate_aligned") is not None else "-",
            len(conv), len(r["sensors"]), medmax(conv, "xy"), medmax(conv, "aligned_xy"), medmax(conv, "local_xy"),
            sum(1 for x in conv if ok(x["xy"], x["yaw"], 0.03, 0.5)),
            sum(1 for x in conv if ok(x["aligned_xy"], x["aligned_yaw"], 0.03, 0.5)),
            sum(1 for x in conv if ok(x["local_xy"], x["local_yaw"], 0.03, 0.5)),
            ", ".join("%d (%s)" % (x["id"], x["state"]) for x in r["sensors"] if x["state"] != "converged") or "none", r["rt"]))
    allx = [x for r in res for x in r["sensors"]]
    conv = [x for x in allx if x["state"] == "converged"]
    observable = [x for x in allx if x["state"] != "unobservable"]
    L += ["",
          "| figure | measured | target |", "|---|---|---|",
          "| observable sensors within 0.03 m / 0.5 deg (absolute) | %d of %d | all |" % (
              sum(1 for x in observable if x["state"] == "converged" and ok(x["xy"], x["yaw"], 0.03, 0.5)), len(observable)),
          "| ... aligned (the whole path fitted onto the truth first) | %d of %d | - |" % (
              sum(1 for x in observable if x["state"] == "converged" and ok(x["aligned_xy"], x["aligned_yaw"], 0.03, 0.5)), len(observable)),
          "| ... in the map around them | %d of %d | - |" % (
              sum(1 for x in observable if x["state"] == "converged" and ok(x["local_xy"], x["local_yaw"], 0.03, 0.5)), len(observable)),
          "| ... within 0.05 m / 1 deg in the map around them | %d of %d | - |" % (
              sum(1 for x in observable if x["state"] == "converged" and ok(x["local_xy"], x["local_yaw"], 0.05, 1.0)), len(observable)),
          "| converged but more than 0.2 m off (absolute) | %d | 0 |" % sum(1 for x in conv if x["xy"] > 0.2),
          "| converged but more than 0.1 m off in the map around them | %d | 0 |" % sum(
              1 for x in conv if x["local_xy"] is not None and x["local_xy"] > 0.1),
          "| robot ATE RMSE (refined, unaligned), median / max | %.3f / %.3f m | - |" % (med([r["ate"] for r in res]), max(r["ate"] for r in res)),
          "| the phase after the bag (robot fits, joint refinement, map, searches), median share of the replay's wall time | %.0f %% | <= 10 %% |" % (100 * med([r["refine_s"] / r["wall_s"] for r in res]))]
    write_section("fixedlogs" + suffix, L)


def ground_truth_views(path):
    """{id: (view, (x, y, yaw_deg))} from a simulated ground_truth.yaml (flow-style lines)."""
    import re
    out = {}
    for line in open(path):
        m = re.search(r"id: (\d+), pose: \{x: ([-\d.e+]+), y: ([-\d.e+]+), yaw_deg: ([-\d.e+]+)\}", line)
        if m:
            v = re.search(r"view: (\w+)", line)
            out[int(m.group(1))] = (v.group(1) if v else "ordinary", tuple(float(m.group(k)) for k in (2, 3, 4)))
    return out


def buildings(args):
    """Random buildings with the hard views (mapshare_simulate --hard-views --no-guess), defaults."""
    from concurrent.futures import ThreadPoolExecutor
    tmp = os.path.join(HERE, "bench", "tmp")
    os.makedirs(tmp, exist_ok=True)
    n = args.building_sensors

    def one(seed):
        sim = simulate(os.path.join(tmp, "hv_%d_%d" % (n, seed)), seed,
                       ["--random-building", str(n), "--hard-views", "--no-guess"])
        rep = replay(sim, os.path.join(tmp, "hv_%d_%d_rep" % (n, seed)), "proposed", seed, profile="real")
        # The same without the robot's sightings in the filters: what they do while mapping.
        nos = replay(sim, os.path.join(tmp, "hv_%d_%d_nosight" % (n, seed)), "proposed", seed, profile="real",
                     extra=["--no-filter-sightings"])
        truth = ground_truth_views(os.path.join(sim, "ground_truth.yaml"))
        local = lambda x: (x.get("mapping_local_error", {}).get("xy_m"), x.get("mapping_local_error", {}).get("yaw_deg"))
        fits = {x["id"]: x for x in rep["refinement"].get("sensors", [])}
        rows = []
        for x in rep["sensors"]:
            view, (tx, ty, tyaw) = truth[x["id"]]
            est = x.get("estimate") or {}
            # Along the corridor: the wall axis nearest to perpendicular to the facing direction.
            along = None
            if "x" in est:
                ex, ey = est["x"] - tx, est["y"] - ty
                facing_x = abs(math.cos(math.radians(tyaw))) > abs(math.sin(math.radians(tyaw)))
                along = abs(ey) if facing_x else abs(ex)
            f = fits.get(x["id"], {})
            rows.append({"id": x["id"], "view": view, "xy": x["error"]["xy_m"], "yaw": x["error"]["yaw_deg"],
                         "along": along, "state": x["state"], "detections": f.get("robot", {}).get("detections", 0),
                         "mapping_xy": x.get("mapping_error", {}).get("xy_m"), "mapping_yaw": x.get("mapping_error", {}).get("yaw_deg"),
                         "mapping_local": local(x), "nosight_local": local(nos["sensors"][len(rows)]),
                         "seeds": x.get("robot_seeds", 0), "search_seeds": x.get("search_seeds", 0),
                         "robot_fit": bool(f.get("robot", {}).get("fit"))})
        print("buildings seed %d: %s, ATE %.3f" % (seed, " ".join("%s %.3f/%s" % (r["view"][:5], r["xy"], r["state"][:4])
                                                             for r in rows), rep["slam"]["ate_rmse_m"]), flush=True)
        return {"seed": seed, "sensors": rows, "ate": rep["slam"]["ate_rmse_m"],
                "refine_s": phase_s(rep["refinement"]), "wall_s": rep["timing"]["wall_s"],
                "bag_s": rep["timing"]["bag_s"], "live_fit_s": rep["timing"].get("live_fit_s", 0.0),
                "live_search_s": rep["timing"].get("live_search_s", 0.0)}

    with ThreadPoolExecutor(max_workers=2) as ex:
        res = list(ex.map(one, range(1, args.seeds + 1)))
    with open(os.path.join(HERE, "bench", "buildings.json"), "w") as f:
        json.dump(res, f, indent=1)
    buildings_md(res, args.seeds, n)


def buildings_md(res, seeds, n):
    """bench/buildings.md from the runs of buildings()."""
    ok = lambda x: x["xy"] <= 0.05 and x["yaw"] <= 0.5
    L = ["## Random buildings with the hard views, no initial guess (`scripts/bench buildings`, %d seeds, %d sensors each, profile real)" % (seeds, n), "",
         "`mapshare_simulate --random-building %d --hard-views --no-guess`: the sensors get in turn an ordinary view, a" % n,
         "plain corridor (2.6 m range, no feature in view), a room seen through its door, a sparse hall (a pillar and a",
         "short wall in its 3 m range), a low mount 0.45 m beside the robot's path, a clock 80 ms ahead. Replayed with",
         "the defaults. Right: `converged` within 0.05 m / 0.5 deg; wrong: `converged` farther; flagged: any other state.", "",
         "| view | sensors | right / wrong / flagged | median error of the converged (m / deg) | placed by the robot's detections |",
         "|---|---|---|---|---|"]
    allx = [x for r in res for x in r["sensors"]]
    for v in HARD_VIEWS:
        ss = [x for x in allx if x["view"] == v]
        if not ss:
            continue
        conv = [x for x in ss if x["state"] == "converged"]
        right = sum(1 for x in conv if ok(x))
        L.append("| %s | %d | %d / %d / %d | %s | %d |" % (
            v.replace("_", " "), len(ss), right, len(conv) - right, len(ss) - len(conv),
            "%.3f / %.2f" % (med([x["xy"] for x in conv]), med([x["yaw"] for x in conv])) if conv else "-",
            sum(1 for x in ss if x["robot_fit"])))
    observable = [x for x in allx if x["state"] != "unobservable"]
    conv = [x for x in allx if x["state"] == "converged"]
    plain = [x for x in allx if x["view"] == "plain_corridor" and x["robot_fit"] and x["along"] is not None]
    plain_nofit = [x for x in allx if x["view"] == "plain_corridor" and not x["robot_fit"]]
    wrong = [x for x in conv if not ok(x)]
    L += ["",
          "| figure | measured | target |", "|---|---|---|",
          "| observable sensors (not flagged unobservable) within 0.05 m / 0.5 deg | %d of %d (%.0f %%) | >= 95 %% |" % (
              sum(1 for x in observable if ok(x)), len(observable), 100.0 * sum(1 for x in observable if ok(x)) / max(1, len(observable))),
          "| plain-corridor sensors placed by the robot's detections: error along the corridor, median / max | %s | <= 0.05 m |" % (
              "%.3f / %.3f m (%d sensors)" % (med([x["along"] for x in plain]), max(x["along"] for x in plain), len(plain)) if plain else "-"),
          "| ... the plain-corridor sensors whose detections gave no fit (too few, or too little coverage): their states | %s | - |" % (
              ", ".join("%s (%d detections)" % (x["state"], x["detections"]) for x in plain_nofit) or "none"),
          "| converged but off by more than 0.05 m / 0.5 deg; by more than 0.2 m | %d; %d | 0 |" % (
              len(wrong), sum(1 for x in wrong if x["xy"] > 0.2)),
          "| robot ATE RMSE (refined), median / max | %.3f / %.3f m | - |" % (med([r["ate"] for r in res]), max(r["ate"] for r in res)),
          "| the phase after the bag (robot fits, joint refinement, map, searches), median (share of the replay's wall time) | %.2f s (%.0f %%) | <= 10 %% |" % (
              med([r["refine_s"] for r in res]), 100 * med([r["refine_s"] / r["wall_s"] for r in res])),
          "| real-time factor, median | %.1fx | - |" % med([r["bag_s"] / r["wall_s"] for r in res])]
    live = [x for x in allx if x.get("mapping_xy") is not None]
    if live:  # what rviz showed and the SLAM's term used at the end of the bag
        L.append("| while mapping (end of the bag, before the final fit): sensors within 0.1 m / 1 deg; > 1 m off; filters restarted from the robot's detections / from the live global search; live fits' / searches' share of the wall time (median) | %d of %d; %d; %d / %d; %.0f / %.0f %% | - |" % (
            sum(1 for x in live if x["mapping_xy"] <= 0.1 and x["mapping_yaw"] <= 1.0), len(live),
            sum(1 for x in live if x["mapping_xy"] > 1.0), sum(x.get("seeds", 0) for x in allx),
            sum(x.get("search_seeds", 0) for x in allx),
            100 * med([r.get("live_fit_s", 0.0) / r["wall_s"] for r in res]),
            100 * med([r.get("live_search_s", 0.0) / r["wall_s"] for r in res])))
    if wrong:
        L += ["", "Converged but off: %s." % "; ".join("seed %d sensor %d (%s) %.3f m / %.2f deg" % (
            r["seed"], x["id"], x["view"], x["xy"], x["yaw"]) for r in res for x in r["sensors"]
            if x["state"] == "converged" and not ok(x))]
    if any(x.get("nosight_local", (None,))[0] is not None for x in allx):
        L += ["", "While mapping, the robot's sightings in the sensors' filters (each particle moved onto them and weighed by",
              "them, README \"In the sensors' filters\") against the same replays with `--no-filter-sightings`: each sensor's",
              "estimate at the end of the bag in the RBPF's map around it (report.json `mapping_local_error`). The two runs",
              "differ from the first comparison on (the SLAM's term uses the filters), so a seed's pair is not a paired sample.", "",
              "| view | sensors | median m, with / without | within 0.1 m / 1 deg, with / without | > 1 m off, with / without |",
              "|---|---|---|---|---|"]
        for v in HARD_VIEWS + ["all"]:
            ss = [x for x in allx if (v == "all" or x["view"] == v) and x.get("mapping_local", (None,))[0] is not None
                  and x.get("nosight_local", (None,))[0] is not None]
            if not ss:
                continue
            w, o = [x["mapping_local"] for x in ss], [x["nosight_local"] for x in ss]
            within = lambda e: sum(1 for a, b in e if a <= 0.1 and b <= 1.0)
            far = lambda e: sum(1 for a, b in e if a > 1.0)
            L.append("| %s | %d | %.2f / %.2f | %d / %d | %d / %d |" % (
                v.replace("_", " "), len(ss), med([a for a, b in w]), med([a for a, b in o]), within(w), within(o), far(w), far(o)))
    with open(os.path.join(HERE, "bench", "buildings.md"), "w") as f:
        f.write("\n".join(L) + "\n")
    print("\n".join(L))


def search(args):
    """The global search's speed and answers as a user meets them: the views bags without the
    robot's detections (every sensor has no guess, so every one is searched), the real profile at
    its 0.10 m cells and with the map at 0.05 m (the issue's target: <= 1 s on 30 x 20 m)."""
    from concurrent.futures import ThreadPoolExecutor
    tmp = os.path.join(HERE, "bench", "tmp")
    os.makedirs(tmp, exist_ok=True)
    fine = os.path.join(tmp, "real_0.05.ini")
    with open(os.path.join(HERE, "config", "real.ini")) as f:
        text = f.read()
    old = "[MappingApplication_occupancyGrid_00_creationOpts]\nresolution = 0.10"
    if old not in text:
        sys.exit("config/real.ini: no 0.10 m grid resolution to replace")
    with open(fine, "w") as f:
        f.write(text.replace(old, old[:-4] + "0.05"))

    def one(job):
        seed, res = job
        sim = os.path.join(tmp, "views_%d" % seed)
        out = os.path.join(tmp, "search_%d_%s" % (seed, res))
        rep = replay(sim, out, "proposed", seed, profile="real",
                     extra=["--no-robot-detection"] + (["--config", fine] if res == "0.05" else []))
        truth = {x["id"]: x for x in rep["sensors"]}
        rows = [{"id": x["id"], "search_s": x["search_s"], "seconds": x["seconds"], "evaluated": x["evaluated"],
                 "map": x["map_m"], "state": x["state"], "xy": truth[x["id"]]["error"]["xy_m"],
                 "yaw": truth[x["id"]]["error"]["yaw_deg"]} for x in rep["refinement"].get("relocated", [])]
        print("search seed %d at %s m: %s" % (seed, res, " ".join("%.2fs/%.3fm/%s" % (r["search_s"], r["xy"], r["state"][:4])
                                                                    for r in rows)), flush=True)
        return {"seed": seed, "resolution": res, "sensors": rows, "ate": rep["slam"]["ate_rmse_m"]}

    with ThreadPoolExecutor(max_workers=2) as ex:
        list(ex.map(lambda seed: simulate(os.path.join(tmp, "views_%d" % seed), seed, ["--scenario", VIEWS]),
                    range(1, args.seeds + 1)))
        res = list(ex.map(one, [(s, r) for s in range(1, args.seeds + 1) for r in ("0.10", "0.05")]))
    with open(os.path.join(HERE, "bench", "search.json"), "w") as f:
        json.dump(res, f, indent=1)
    search_md(res, args.seeds)


def search_md(res, seeds):
    """bench/search.md from the runs of search()."""
    L = ["## Global search, no guess (`scripts/bench search`, %d seeds of config/scenarios/views.yaml, profile real, no detections)" % seeds, "",
         "Every sensor of the views scenario is searched (no guess, `--no-robot-detection`), on the refined map of the whole",
         "floor. Time of the search alone (branch and bound over every position and yaw, two modes) and with the fits of",
         "its two modes against the refined path; two replays run at a time on the 2 cores.", "",
         "| map | searches | search s, median / p90 / max | with the fits s, median / max | evaluations, median | converged within 0.05 m / farther / flagged | target |",
         "|---|---|---|---|---|---|---|"]
    for r_ in ("0.10", "0.05"):
        ss = [x for r in res if r["resolution"] == r_ for x in r["sensors"]]
        if not ss:
            continue
        t = sorted(x["search_s"] for x in ss)
        conv = [x for x in ss if x["state"] == "converged"]
        right = sum(1 for x in conv if x["xy"] <= 0.05 and x["yaw"] <= 0.5)
        m = ss[0]["map"]
        L.append("| %.0f x %.0f m at %.2f m | %d | %.2f / %.2f / %.2f | %.2f / %.2f | %.2g | %d / %d / %d | %s |" % (
            med([x["map"][0] for x in ss]), med([x["map"][1] for x in ss]), m[2], len(ss), med(t), t[int(0.9 * (len(t) - 1))], t[-1],
            med([x["seconds"] for x in ss]), max(x["seconds"] for x in ss), med([x["evaluated"] for x in ss]),
            right, len(conv) - right, len(ss) - len(conv), "<= 1 s (30 x 20 m at 0.05 m)" if r_ == "0.05" else "-"))
    wrong = {}
    for r in res:
        for x in r["sensors"]:
            if x["state"] == "converged" and x["xy"] > 0.2:
                wrong.setdefault(VIEW_NAMES.get(x["id"], str(x["id"])), []).append(x["xy"])
    L += ["", "The floor is larger than the target's 30 x 20 m; the search's cost grows with the map's area.",
          "Converged farther than 0.2 m (both resolutions; without the detections, see the views table for them): %s." % (
              "; ".join("%s %d times (%.1f-%.1f m)" % (k, len(v), min(v), max(v)) for k, v in sorted(wrong.items())) or "none")]
    with open(os.path.join(HERE, "bench", "search.md"), "w") as f:
        f.write("\n".join(L) + "\n")
    print("\n".join(L))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=["bench", "slam", "refine", "reallogs", "experiments", "views", "search", "buildings", "fixedlogs", "claimb", "crowd"])
    ap.add_argument("--logs", default=os.path.join(HERE, "bench", "logs"), help="folder of CARMEN logs (reallogs, fixedlogs)")
    ap.add_argument("--max-range", type=float, default=None, help="real logs: override the profile's robot range cap")
    ap.add_argument("--no-guess", action="store_true", help="refine, fixedlogs: remove every initial_pose (-> bench/noguess.md, fixedlogs_noguess.md)")
    ap.add_argument("--no-live-robot-fit", action="store_true",
                    help="refine: replay with --no-live-robot-fit (-> bench/noguess_nolive.md, refine_nolive.md)")
    ap.add_argument("--no-live-search", action="store_true",
                    help="refine: replay with --no-live-search (-> bench/noguess_nosearch.md)")
    ap.add_argument("--no-robot-detection", action="store_true",
                    help="refine: replay with --no-robot-detection (-> bench/noguess_nodet.md)")
    ap.add_argument("--building-seeds", type=int, default=5)
    ap.add_argument("--building-sensors", type=int, default=6, help="buildings: sensors per building")
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--joint-rounds", type=int, default=2, help="claimb: the rounds where the sensors move the path")
    ap.add_argument("--overhead-seeds", type=int, default=10)
    ap.add_argument("--sensor-counts", type=int, nargs="+", default=[4, 20, 100])
    ap.add_argument("--particle-counts", type=int, nargs="+", default=[30, 100, 300])
    a = ap.parse_args()
    if a.seeds is None:
        a.seeds = {"bench": 50, "slam": 10, "refine": 50, "reallogs": 3, "experiments": 20, "views": 8, "search": 8, "buildings": 20, "fixedlogs": 3, "claimb": 12, "crowd": 3}[a.what]
    {"bench": bench, "slam": slam, "refine": refine, "reallogs": reallogs, "experiments": experiments,
     "views": views, "search": search, "buildings": buildings, "fixedlogs": fixedlogs, "claimb": claimb, "crowd": crowd}[a.what](a)

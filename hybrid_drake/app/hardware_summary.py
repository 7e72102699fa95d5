"""The hardware run's summary (diagrams/hardware.py run_session) as the lines `hybrid-drake hardware` prints."""

from __future__ import annotations


def format_summary(s: dict) -> str:
    lines = []
    f = s["frames"]
    lines.append(f"frames: {f['sent']} sent, {f['received']} received, {f['malformed']} malformed")
    if "loop" in s:
        lp = s["loop"]
        lines.append(f"loop: {lp['duration_s']:.3f} s, {lp['ticks']} ticks, final mode {lp['final_mode']}, "
                     f"{lp['limit_clamps']} values limited, {lp['protocol_clamps']} clamped by the protocol")
    if s.get("timing", {}).get("n"):
        t = s["timing"]
        lines.append(f"loop period (nominal {t['nominal_ms']:.3f} ms): p50 {t['p50_ms']:.3f} ms, "
                     f"p99 {t['p99_ms']:.3f} ms, max {t['max_ms']:.3f} ms, jitter (std) {t['jitter_std_ms']:.3f} ms, "
                     f"{t['deadline_misses']} deadline misses ({t['misses_per_min']:.0f} per minute; slots dropped), "
                     f"{t['overruns']} overruns")
        if "tick_cpu_p50_ms" in t:
            lines.append(f"tick (sensors to joint command): CPU p50 {t['tick_cpu_p50_ms']:.3f} ms, "
                         f"p99 {t['tick_cpu_p99_ms']:.3f} ms, max {t['tick_cpu_max_ms']:.3f} ms; span p50 "
                         f"{t['tick_span_p50_ms']:.3f} ms, p99 {t['tick_span_p99_ms']:.3f} ms, "
                         f"max {t['tick_span_max_ms']:.3f} ms")
    if "mpc" in s.get("loop", {}):
        m = s["loop"]["mpc"]
        lines.append(f"MPC ({m['execution']}): {m['submitted']:.0f} solves, {m['late']:.0f} late, "
                     f"{m['failed']:.0f} failed, solve {m['solve_ms_mean']:.2f} ms mean; solution age at use "
                     f"p50 {m['age_p50_ms'] or 0:.1f} ms, p99 {m['age_p99_ms'] or 0:.1f} ms, "
                     f"max {m['age_max_ms']:.1f} ms")
    if "virtual" in s:
        v = s["virtual"]
        lines.append(f"virtual robot: {v['replies']} replies, {v['dropped']} dropped, "
                     f"base after shutdown at {v['base_xyz']}, "
                     f"drives still active: {', '.join(v['active_drives']) or 'none'}")
    if "realtime" in s:
        r = s["realtime"]
        lines.append(f"realtime: {r['scheduler']}, CPUs {r['cpus']}, CPU wake-up latency "
                     f"{r.get('cpu_wakeup_latency', 'as the OS has it')}, gc frozen: {r['gc_frozen']}")
        lines += [f"  warning: {w}" for w in r["warnings"]]
    lines.append(f"faults: {len(s['faults'])}")
    lines += [f"  t={x['t']:.3f} s  {x['block']}: {x['cause']}" for x in s["faults"]]
    lines.append(f"stopped: {s['stop']['text']}")
    return "\n".join(lines)

#!/usr/bin/env python3
"""Cross-check hybridc's values against Storm on hybridc's PRISM export.

    check.py --prism OUT.prism [--props OUT.props] --values DIR/values.csv [--rel 1e-6]

Storm model-checks the first property of OUT.props (e.g. `R{"value"}min=? [ F hyb_done ]`
or `R{"value"}max=? [ Cdiscount=0.9 ]`) on every state of OUT.prism (the export declares
`init true endinit`, so every state is initial and is built). Each row of values.csv
(`mode,<state vars>,value,action`) is matched to the Storm state with the same variable
valuation and `hyb_done = false`, and must satisfy

    |storm - hybridc| <= rel * max(1, |storm|)     (equal infinities are equal).

Exit status: 0 when every row matches, 1 on a mismatch or a missing state, 2 on a usage or
Storm error. Written for stormpy 2.x (the API of 1.x is used as a fallback).
"""

import argparse
import csv
import math
import re
import sys
import time

import stormpy

try:
    import stormpy.info as storm_info
except ImportError:  # pragma: no cover
    storm_info = None

try:  # stormpy >= 2.0
    import stormpy.environments as storm_env
except ImportError:  # pragma: no cover - stormpy 1.x
    storm_env = None


def parse_args():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--prism", required=True, help="the exported PRISM file")
    ap.add_argument("--props", help="the properties file (default: PRISM path with .props)")
    ap.add_argument("--values", required=True, help="hybridc's values.csv")
    ap.add_argument("--rel", type=float, default=1e-6, help="relative tolerance (default 1e-6)")
    ap.add_argument("--precision", type=float, default=1e-10,
                    help="Storm's (relative) min-max solver precision (default 1e-10)")
    ap.add_argument("--mode-order", help="comma-separated mode names for mode = 0, 1, ...; default: "
                    "a `// mode <i> = <name>` comment map in the PRISM file, else the order of first "
                    "appearance in values.csv")
    ap.add_argument("--show", type=int, default=5, help="how many states to print (default 5)")
    return ap.parse_args()


# --- stormpy API, 2.x first, 1.x fallback -------------------------------------------------

def parse_properties(text, prog):
    if hasattr(stormpy, "parse_properties_for_prism_program"):  # 1.x
        return stormpy.parse_properties_for_prism_program(text, prog)
    return stormpy.parse_properties(text, prog)


def build_model(prog, props):
    if hasattr(stormpy, "build_sparse_model_with_options"):  # 1.x
        opts = stormpy.BuilderOptions([p.raw_formula for p in props])
        opts.set_build_state_valuations()
        opts.set_build_choice_labels()
        return stormpy.build_sparse_model_with_options(prog, opts)
    opts = stormpy.BuilderOptions(props)
    opts.set_build_state_valuations()
    opts.set_build_choice_labels()
    return stormpy.build_model(prog, options=opts)


def make_environment(precision):
    if storm_env is not None:
        env = storm_env.sound()
        mm = env.solver().min_max()
        mm.precision = stormpy.Rational(precision)
        mm.relative_termination_criterion = True
        return env, "sound, min-max %s, precision %g relative" % (mm.method, float(mm.precision))
    env = stormpy.Environment()  # pragma: no cover - 1.x
    mm = env.solver_environment.minmax_solver_environment
    mm.precision = stormpy.Rational(precision)
    mm.relative = True
    return env, "min-max %s, precision %g relative" % (mm.method, precision)


def valuation_columns(model):
    """{variable name: [value of state s for s in states]}"""
    sv = model.state_valuations
    cols = {}
    if hasattr(sv, "get_all_variables"):  # 2.x
        for v in sv.get_all_variables():
            vals = sv.get_values_states(v)
            cols[v.name] = [v_ if isinstance(v_, (bool, int)) else int(v_) for v_ in vals]
        return cols
    import json  # pragma: no cover - 1.x: per-state JSON
    for s in range(model.nr_states):
        for k, v in json.loads(str(sv.get_json(s))).items():
            cols.setdefault(k, []).append(v)
    return cols


def state_value(result, s):
    return float(result.get_value(s)) if hasattr(result, "get_value") else float(result.at(s))


# --- the check ------------------------------------------------------------------------------

def to_float(text):
    t = text.strip().lower()
    if t in ("inf", "+inf", "infinity"):
        return math.inf
    if t in ("-inf", "-infinity"):
        return -math.inf
    return float(t)


def rel_diff(storm, ours):
    """|storm - ours| / max(1, |storm|); 0 for equal infinities, inf for unequal ones."""
    if math.isinf(storm) or math.isinf(ours) or math.isnan(storm) or math.isnan(ours):
        return 0.0 if storm == ours else math.inf
    return abs(storm - ours) / max(1.0, abs(storm))


def mode_map_from_prism(text):
    """Optional comment map `// mode 0 = name` (or `// mode 0: name`) in the export."""
    m = {}
    for i, name in re.findall(r"//\s*mode\s+(\d+)\s*[=:]\s*([A-Za-z_][A-Za-z0-9_]*)", text):
        m[name] = int(i)
    return m


def grids_from_prism(text):
    """Real axes of a gridded export: `// grid x lo=.. step=.. points=..` (the PRISM variable
    is the grid index of the point lo + step * i)."""
    g = {}
    for name, lo, step, points in re.findall(
            r"//\s*grid\s+([A-Za-z_][A-Za-z0-9_]*)\s+lo=(\S+)\s+step=(\S+)\s+points=(\d+)", text):
        g[name] = (float(lo), float(step), int(points))
    return g


def grid_index(text, axis):
    """The grid index of a values.csv coordinate (it must lie on the grid)."""
    lo, step, points = axis
    x = (float(text) - lo) / step
    i = int(round(x))
    if abs(x - i) > 1e-6 or not 0 <= i < points:
        raise ValueError("%s is not a grid point of lo=%g step=%g points=%d" % (text, lo, step, points))
    return i


def main():
    sys.stdout.reconfigure(line_buffering=True)
    a = parse_args()
    props_path = a.props or re.sub(r"\.prism$", "", a.prism) + ".props"
    with open(props_path) as f:
        lines = [l.strip() for l in f if l.strip() and not l.strip().startswith("//")]
    if not lines:
        print("error: no property in %s" % props_path, file=sys.stderr)
        return 2
    prop_text = lines[0]
    with open(a.prism) as f:
        prism_text = f.read()
    grids = grids_from_prism(prism_text)

    with open(a.values, newline="") as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], [r for r in rows[1:] if r]
    if header[0] != "mode" or header[-2:] != ["value", "action"]:
        print("error: unexpected values.csv header %s" % header, file=sys.stderr)
        return 2
    state_vars = header[1:-2]

    print("storm     %s (stormpy %s)" % (storm_info.storm_version() if storm_info else "?", getattr(stormpy, "__version__", "?")))
    print("prism     %s" % a.prism)
    print("property  %s" % prop_text)
    print("values    %s (%d rows; variables %s)" % (a.values, len(rows), ", ".join(state_vars)))
    t0 = time.time()
    try:
        prog = stormpy.parse_prism_program(a.prism)
        props = parse_properties(prop_text, prog)
        model = build_model(prog, props)
        env, env_text = make_environment(a.precision)
        t1 = time.time()
        result = stormpy.model_checking(model, props[0], only_initial_states=False, environment=env)
    except Exception as e:  # Storm reports parse and model errors as exceptions
        print("error: Storm failed: %s: %s" % (type(e).__name__, e), file=sys.stderr)
        return 2
    t2 = time.time()
    print("model     %s, %d states, %d choices, %d transitions (built in %.2f s)"
          % (model.model_type, model.nr_states, model.nr_choices, model.nr_transitions, t1 - t0))
    print("solver    %s (checked in %.2f s)" % (env_text, t2 - t1))

    cols = valuation_columns(model)
    missing_vars = [v for v in state_vars if v not in cols]
    if missing_vars:
        print("error: PRISM has no variable(s) %s (it has %s)" % (missing_vars, sorted(cols)), file=sys.stderr)
        return 1
    if "hyb_done" not in cols:
        print("error: PRISM has no variable hyb_done", file=sys.stderr)
        return 1

    # Modes: checked only when there are several and the PRISM has a `mode` variable.
    mode_names = list(dict.fromkeys(r[0] for r in rows))
    use_mode = len(mode_names) > 1
    mode_index = {}
    if use_mode:
        if "mode" not in cols or "mode" in state_vars:
            print("error: values.csv has %d modes but the PRISM has no (separate) `mode` variable"
                  % len(mode_names), file=sys.stderr)
            return 1
        if a.mode_order:
            mode_index = {n: i for i, n in enumerate(a.mode_order.split(","))}
            source = "--mode-order"
        else:
            mode_index = mode_map_from_prism(prism_text)
            source = "PRISM comments"
            if not mode_index:
                mode_index = {n: i for i, n in enumerate(mode_names)}
                source = "first appearance in values.csv"
        print("modes     %s (from %s)" % (", ".join("%s=%d" % kv for kv in sorted(mode_index.items(), key=lambda kv: kv[1])), source))
    key_vars = state_vars + (["mode"] if use_mode else [])

    # Storm states by valuation (hyb_done false only).
    index = {}
    done = cols["hyb_done"]
    for s in range(model.nr_states):
        if done[s]:
            continue
        key = tuple(int(cols[v][s]) for v in key_vars)
        if key in index:
            print("error: two Storm states with valuation %s" % (key,), file=sys.stderr)
            return 2
        index[key] = s

    n_ok = n_bad = n_missing = 0
    worst = (0.0, None)
    shown = []
    matched = set()
    for r in rows:
        vals = [grid_index(x, grids[n]) if n in grids else int(x)
                for n, x in zip(state_vars, r[1:-2])]
        if use_mode:
            if r[0] not in mode_index:
                print("MISSING mode %s in the mode map" % r[0])
                n_missing += 1
                continue
            vals.append(mode_index[r[0]])
        key = tuple(vals)
        desc = ", ".join("%s=%s" % (n, v) for n, v in zip(state_vars, r[1:-2]))
        if use_mode:
            desc = "mode=%s, %s" % (r[0], desc)
        s = index.get(key)
        if s is None:
            n_missing += 1
            if n_missing <= 10:
                print("MISSING  (%s): no Storm state with this valuation and hyb_done=false" % desc)
            continue
        matched.add(s)
        ours = to_float(r[-2])
        storm = state_value(result, s)
        d = rel_diff(storm, ours)
        if d > worst[0] or worst[1] is None:
            worst = (d, (desc, storm, ours))
        if len(shown) < a.show:
            shown.append((desc, storm, ours, d))
        if d <= a.rel:
            n_ok += 1
        else:
            n_bad += 1
            if n_bad <= 10:
                print("MISMATCH (%s): storm %.12g, hybridc %.12g, relative difference %.3g"
                      % (desc, storm, ours, d))

    for desc, storm, ours, d in shown:
        print("  (%s): storm %.12g, hybridc %.12g, rel diff %.2e" % (desc, storm, ours, d))
    extra = len(index) - len(matched)
    print("compared  %d states: %d within %g, %d mismatched, %d missing in Storm; "
          "%d Storm states (hyb_done=false) not in values.csv"
          % (len(rows), n_ok, a.rel, n_bad, n_missing, extra))
    if worst[1] is not None:
        desc, storm, ours = worst[1]
        print("max rel   %.3e at (%s): storm %.15g, hybridc %.15g" % (worst[0], desc, storm, ours))
    ok = n_bad == 0 and n_missing == 0 and len(rows) > 0
    print("RESULT    %s" % ("PASS" if ok else "FAIL"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

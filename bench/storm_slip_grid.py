"""Storm's side of the slip-grid benchmark: build the PRISM export, solve it, report times,
peak memory and the value at (x=0, y=0).

Usage: python storm_slip_grid.py MODEL.prism MODEL.props [PRECISION]
(PRECISION: Storm's relative termination precision, default 1e-6 as in Storm itself.)
"""

import resource
import sys
import time

import stormpy


def main():
    prism, props_path = sys.argv[1], sys.argv[2]
    precision = float(sys.argv[3]) if len(sys.argv) > 3 else 1e-6
    t0 = time.time()
    prog = stormpy.parse_prism_program(prism)
    props = stormpy.parse_properties(open(props_path).read().strip(), prog)
    opts = stormpy.BuilderOptions([p.get_raw_formula() for p in props])
    opts.set_build_state_valuations()
    model = stormpy.build_model(prog, options=opts)
    t1 = time.time()
    env = stormpy.Environment()
    mm = env.solver().min_max()
    mm.precision = stormpy.Rational(precision)
    mm.relative_termination_criterion = True
    res = stormpy.model_checking(model, props[0], only_initial_states=False, environment=env)
    t2 = time.time()
    sv = model.state_valuations
    variables = {v.name: v for v in sv.get_all_variables()}
    start = None
    for s in range(model.nr_states):
        vals = {name: sv.get_value(s, var) for name, var in variables.items()}
        if vals.get("x") == 0 and vals.get("y") == 0 and not vals.get("hyb_done"):
            start = res.get_value(s)
            break
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024
    print(f"storm: {model.nr_states} states, {model.nr_transitions} transitions, "
          f"build {t1 - t0:.2f} s, solve {t2 - t1:.2f} s, total {t2 - t0:.2f} s, "
          f"peak RSS {rss} MiB, V(0,0) = {start!r} (precision {precision:g} relative)")


if __name__ == "__main__":
    main()

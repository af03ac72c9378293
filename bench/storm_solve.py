"""Storm's side of a benchmark: build a PRISM model with its constants set, solve its first
property with Storm's default method at a relative precision, and report the times, peak
memory and the value at one state.

Usage: python storm_solve.py MODEL.prism MODEL.props PRECISION CONSTS STATE [METHOD]
(CONSTS: `NAME=VALUE,...` for the model's undefined constants, or ""; STATE: `var=value,...`,
the state whose value is printed; METHOD: a min-max method of Storm such as
`policy_iteration` or `sound_value_iteration`; Storm's default (topological, value iteration
within each strongly connected component) where left out.)
"""

import re
import resource
import sys
import tempfile
import time

import stormpy


def with_constants(path, consts):
    """The model's text with each `const int|double NAME;` given its value."""
    text = open(path).read()
    for kv in filter(None, consts.split(",")):
        name, value = kv.split("=")
        text = re.sub(rf"const (int|double) {name};", rf"const \1 {name} = {value};", text)
    tmp = tempfile.NamedTemporaryFile("w", suffix=".prism", delete=False)
    tmp.write(text)
    tmp.close()
    return tmp.name


def main():
    prism, props_path, precision = sys.argv[1], sys.argv[2], float(sys.argv[3])
    consts, state = sys.argv[4], dict(kv.split("=") for kv in sys.argv[5].split(","))
    t0 = time.time()
    prog = stormpy.parse_prism_program(with_constants(prism, consts))
    props = stormpy.parse_properties(open(props_path).read().strip(), prog)
    opts = stormpy.BuilderOptions([p.get_raw_formula() for p in props])
    opts.set_build_state_valuations()
    model = stormpy.build_model(prog, options=opts)
    t1 = time.time()
    env = stormpy.Environment()
    mm = env.solver().min_max()
    mm.precision = stormpy.Rational(precision)
    mm.relative_termination_criterion = True
    if len(sys.argv) > 6:
        mm.method = type(mm.method)[sys.argv[6].upper()]
    res = stormpy.model_checking(model, props[0], only_initial_states=False, environment=env)
    t2 = time.time()
    sv = model.state_valuations
    variables = {v.name: v for v in sv.get_all_variables()}
    value = None
    for s in range(model.nr_states):
        if all(str(sv.get_value(s, variables[k])).lower() == v.lower() for k, v in state.items()):
            value = res.get_value(s)
            break
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024
    print(f"storm: {model.nr_states} states, {model.nr_transitions} transitions, "
          f"build {t1 - t0:.2f} s, solve {t2 - t1:.2f} s, total {t2 - t0:.2f} s, "
          f"peak RSS {rss} MiB, value {value!r} (precision {precision:g} relative, {mm.method})")


if __name__ == "__main__":
    main()

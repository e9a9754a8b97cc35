"""Run Storm (through stormpy) on a PRISM model emitted by cellc.

Usage: check.py MODEL.prism PROPS.props [PARSE_ONLY_PROPERTY ...]

Parses the model and every property of the properties file (lines that are not
comments), builds the model once for all of them, checks each, and prints one JSON
object on stdout:
{"states", "transitions", "choices", "deadlocks", "build_s", "parsed_only",
 "results": [{"property", "value" (number or bool), "seconds"}]}
Properties given on the command line are only parsed against the model (Storm's
reward-bounded forms, which the properties file keeps commented out for PRISM).
Exit code 0 when everything parsed and was checked; 1 with a message on stderr
otherwise.
"""
import json
import sys
import time

import stormpy


def main():
    model_path, props_path = sys.argv[1], sys.argv[2]
    parse_only = sys.argv[3:]
    start = time.time()
    program = stormpy.parse_prism_program(model_path)
    lines = [
        line.strip()
        for line in open(props_path, encoding="utf-8").read().splitlines()
        if line.strip() and not line.strip().startswith("//")
    ]
    properties = stormpy.parse_properties("\n".join(lines), program)
    parsed_only = 0
    for extra in parse_only:
        parsed_only += len(stormpy.parse_properties(extra, program))
    model = stormpy.build_model(program, properties)
    build_s = time.time() - start
    deadlocks = 0
    if model.labeling.contains_label("deadlock"):
        deadlocks = model.labeling.get_states("deadlock").get_number_of_set_bits()
    init = model.initial_states[0]
    results = []
    for prop in properties:
        t0 = time.time()
        env = stormpy.Environment()
        result = stormpy.model_checking(model, prop, only_initial_states=True, environment=env)
        if "Qualitative" in type(result).__name__:
            value = bool(result.get_truth_values_vector()[init])
        else:
            value = float(result.get_value(init))
        results.append({"property": str(prop.get_raw_formula()), "value": value, "seconds": time.time() - t0})
    print(json.dumps({
        "states": model.nr_states,
        "transitions": model.nr_transitions,
        "choices": model.nr_choices,
        "deadlocks": deadlocks,
        "build_s": build_s,
        "parsed_only": parsed_only,
        "results": results,
    }))


if __name__ == "__main__":
    try:
        main()
    except Exception as e:  # report, never a traceback-only failure
        print(f"storm check failed: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)

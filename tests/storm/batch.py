"""Run Storm (through stormpy) on several PRISM models in one process.

Usage: batch.py JOB.json

JOB.json is {"models": [{"path": MODEL.prism, "properties": [{"name", "formula"}]}]}.
A model may name its linear equation solver ("linear_solver": "topological", say, one
of Storm's EquationSolverType names): set explicitly, Storm keeps to it, where the
default lets it pick a solver of its own for expected rewards that runs out of memory
on the underbody cell's chain of 200 000 states.
A path ending in `.drn` is a model in Storm's explicit format (a chain cellc wrote
with `prism --format drn`); its properties speak of its labels only.
Each model is parsed and built once for all its properties, and every property is
checked from the initial state. Prints one JSON object on stdout:
{"models": [{"path", "states", "build_s", "results": {NAME: VALUE}}]}
where VALUE is a number, "inf" for an infinite expectation, or a bool for a
qualitative property (`P>=p [...]`). Exit code 1 with a message on stderr when a
model or a property does not parse or cannot be checked.
"""
import json
import math
import sys
import time

import stormpy


def check_model(job):
    start = time.time()
    names = [p["name"] for p in job["properties"]]
    formulas = [p["formula"] for p in job["properties"]]
    if job["path"].endswith(".drn"):
        model = stormpy.build_model_from_drn(job["path"])
        properties = stormpy.parse_properties(";\n".join(formulas))
    else:
        program = stormpy.parse_prism_program(job["path"])
        properties = stormpy.parse_properties(";\n".join(formulas), program)
    if len(properties) != len(formulas):
        raise ValueError(f"{job['path']}: {len(formulas)} formulas gave {len(properties)} properties")
    if not job["path"].endswith(".drn"):
        model = stormpy.build_model(program, properties)
    build_s = time.time() - start
    init = model.initial_states[0]
    # Storm's own default environment unless a solver is named: with an environment
    # passed in, the MDP checks of tests/props.rs wrote more than JSON on stdout.
    options = {}
    if "linear_solver" in job:
        import stormpy.developer as developer
        env = stormpy.Environment()
        kind = getattr(developer.EquationSolverType, job["linear_solver"].upper())
        env.solver().set_linear_equation_solver_type(kind)
        options["environment"] = env
    results = {}
    for name, prop in zip(names, properties):
        result = stormpy.model_checking(model, prop, only_initial_states=True, **options)
        if "Qualitative" in type(result).__name__:
            results[name] = bool(result.get_truth_values_vector()[init])
        else:
            value = float(result.get_value(init))
            results[name] = "inf" if math.isinf(value) else value
    return {"path": job["path"], "states": model.nr_states, "build_s": build_s, "results": results}


def main():
    with open(sys.argv[1], encoding="utf-8") as f:
        jobs = json.load(f)
    print(json.dumps({"models": [check_model(job) for job in jobs["models"]]}))


if __name__ == "__main__":
    try:
        main()
    except Exception as e:  # report, never a traceback-only failure
        print(f"storm batch failed: {type(e).__name__}: {e}", file=sys.stderr)
        sys.exit(1)

"""Sample paths of a dtmc emitted by `cellc prism --model dtmc` with Storm's
program-level simulator (which, like PRISM's simulator, never builds the state space)
and estimate P=? [ F "interrupted_ROBOT" ]: the probability that ROBOT is interrupted
during one cycle. Each path stops where the model absorbs (cycle_completed) or
dead-ends. The label is evaluated on the state's variables, as the model defines it
(ph_ROBOT in {BROKEN, RETURNING, REPAIRING}; the simulator's own labelling is not
used).

Usage: simulate.py MODEL.prism PATHS SEED [ROBOT]   (ROBOT defaults to R00)
"""
import json, math, sys, time
import stormpy, stormpy.simulator
program = stormpy.parse_prism_program(sys.argv[1])
n = int(sys.argv[2]); seed = int(sys.argv[3])
robot = sys.argv[4] if len(sys.argv) > 4 else "R00"
sim = stormpy.simulator.create_simulator(program, seed=seed)
def val(st):
    return st if isinstance(st, dict) else json.loads(str(st))
def completed(v):
    robots = [k[3:] for k in v if k.startswith("ph_")]
    return all(v[k] for k in v if k.startswith("done_")) and all(v["ph_"+r] == 0 and v["loc_"+r] == 0 for r in robots)
hits = 0; steps = 0; t = time.time()
for i in range(n):
    st, _, _ = sim.restart()
    while True:
        v = val(st)
        if v["ph_" + robot] in (3, 4, 5):
            hits += 1; break
        if completed(v) or sim.is_done():
            break
        st, _, _ = sim.step()
        steps += 1
    if (i + 1) % 2000 == 0:
        q = hits / (i + 1)
        print(f"after {i+1} paths: {q:.4f} +- {1.96*math.sqrt(q*(1-q)/(i+1)):.4f} ({time.time()-t:.0f} s)", flush=True)
p = hits / n
half = 1.96 * math.sqrt(p * (1 - p) / n)
print(f"paths {n} hits {hits} estimate {p:.4f} +- {half:.4f} (95%) steps/path {steps/n:.1f} time {time.time()-t:.1f}s")

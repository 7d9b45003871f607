"""Identify two hinge groups of the GCM from a reference made by the model itself, so that the
answer is known: seed 001's SQP from x0 = 1, Eq. 3.1 under velocity-error constraints.

    python examples/identify.py            # about half a minute on 2 cores
"""

import hingebody as hb
from hingebody import identify, make_problem

car = hb.load_vehicle("vehicles/gcm")
truth = {"body": 0.9, "frame": 1.15}
reference = hb.CrashModel(car, "ece_r33").run(truth)  # any CrashResult, run folder or test file will do
problem = make_problem(car, reference, scenario="ece_r33", groups=list(truth))
res = identify(problem, workers=2, out="out/example_identify")
print(res.message)
for name, value in res.x_dict.items():
    print(f"{name}: identified {value:.4f}, truth {truth[name]}")

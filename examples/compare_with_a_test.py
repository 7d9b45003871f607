"""The tube-crush model against the CalculiX run it was derived from, rated as a test is rated
(ISO/TS 18571, pulse figures); with NHTSA test 10146 beside the repository, the GCM against it too.

    python examples/compare_with_a_test.py
"""

from pathlib import Path

import hingebody as hb
from hingebody.metrics import compare, format_table

tube = hb.load_vehicle("vehicles/tube_crush")
fe = hb.read_reference("vehicles/tube_crush/reference/crush_500kg_15ms.csv")
run = hb.simulate(tube, "500kg_15ms")
print(format_table(compare(run, fe, {"mass: velocity x": "mass velocity"})))

test = Path("../shared/reference/nhtsa-10146")  # the public NHTSA test (README: where to get it)
if (test / "v10146.EV5").is_file():
    gcm = hb.simulate(hb.load_vehicle("vehicles/gcm"), "nhtsa_10146")
    print(format_table(compare(gcm, hb.read_reference(test), {"crossmember_left: acceleration x": "093"})))
else:
    print(f"(NHTSA test 10146 not found at {test}: the GCM comparison is skipped)")

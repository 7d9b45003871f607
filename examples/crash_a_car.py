"""Crash the shipped GCM into the full-width rigid wall and read what a crash report reads.

    python examples/crash_a_car.py            # from the repository's root
"""

import hingebody as hb
from hingebody.run_writer import write_run

car = hb.load_vehicle("vehicles/gcm")
result = hb.simulate(car)  # the vehicle's first scenario: US NCAP, 56 km/h
pulse = result.pulse["B_pillar_bot"]
print(f"{car.name}: {car.mass:.0f} kg at {result.scenario['speed [m/s]'] * 3.6:.0f} km/h")
print(f"B-pillar: peak {pulse['peak [g]']:.1f} g, dynamic crush {pulse['dynamic crush [m]'] * 1e3:.0f} mm, "
      f"rebound {pulse['rebound velocity [m/s]']:.2f} m/s")
print(f"barrier force peak CFC60 {result.summary['barrier force peak CFC60 [kN]']:.0f} kN")
write_run(result, car, "out/example_crash", pictures=True)  # traces, hinges, summary and the pictures
print("wrote out/example_crash")

"""A regression test against stored FE traces, as a user keeps one in their own suite: the tube
model must still match its CalculiX run (velocity of the impact mass, ISO/TS 18571 R >= 0.9, Δv
within 3 %), or the assertion names every figure that moved.

    python examples/regression_test.py    # or collect it with pytest
"""

import hingebody as hb
from hingebody.testing import assert_matches


def test_the_tube_still_matches_its_fe_run():
    run = hb.simulate(hb.load_vehicle("vehicles/tube_crush"), "500kg_15ms")
    assert_matches(run, "vehicles/tube_crush/reference/crush_500kg_15ms.csv",
                   channels={"mass: velocity x": "mass velocity"}, rating_min=0.9, delta_v_tol=0.03,
                   peak_tol=None, crush_tol=None, time_tol=None)


if __name__ == "__main__":
    test_the_tube_still_matches_its_fe_run()
    print("the tube model matches its FE run")

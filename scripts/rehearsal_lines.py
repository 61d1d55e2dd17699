"""What the simulation's rehearsal lines (`MMGRASP_SIM_REHEARSE=1 mmgrasp sim`) say about one
candidate, shared by scripts/fit_hold_model.py and scripts/fused_orders.py. No numpy."""

# A neighbour moved this far or more fails the trial (the simulation's disturbance bar), m.
DISTURBED_M = 0.02


def holds(c):
    """The candidate lifts the object it aims at, keeps it, and moves nothing it reaches 2 cm or
    more (whether that object fits the instruction is `on_target`, apart)."""
    a = c["attempt"]
    return (
        a is not None
        and a.startswith("Lifted")
        and "held: true" in a
        and c["aimed_id"] is not None
        and c["lifted_id"] == c["aimed_id"]
        and (c["disturbance_m"] or 0.0) < DISTURBED_M
    )

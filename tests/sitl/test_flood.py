"""A hover under a ground-link flood, over real processes on loopback (docs/architecture.md §2,
"Loop order and budgets"): ``python -m sim --record`` + ``python -m autopilot.service`` + a
ground station + the flooder ``python -m sim.flood``, shared by the module (:class:`sim.
bench_flood.HoverRig`: the vehicle in ALT_HOLD at ~2 m on the sim's transmitter).

1. 20 000 seeded fuzzed frames as fast as the kernel takes them: the hover holds (the sim's
   recorded truth: height ±0.3 m, tilt ≤ 5°), and the vehicle counted the flood;
2. a valid-request flood (HEARTBEAT + PARAM_REQUEST_LIST + REQUEST_MESSAGE): the hover holds
   and the answers to the flooder are capped (PARAM_VALUE: no download restarted or multiplied).

Lockstep as fast as it goes: the flight does not depend on the machine's speed, only on what the
vehicle did with the frames; late steps are the benchmark's (``quadpilot bench``), never here.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from autopilot.service.ground_budget import (
    PARAM_VALUES_BURST,
    PARAM_VALUES_PER_S,
    QUERIES_BURST,
    QUERIES_PER_S,
)
from sim.bench_flood import (
    HEIGHT_LIMIT_M,
    TILT_LIMIT_DEG,
    FloodResult,
    HoverRig,
    fuzz_args,
    request_flood_args,
)

REQUEST_RATE_HZ = 5000.0
REQUEST_S = 2.0


@pytest.fixture(scope="module")
def floods() -> Iterator[list[FloodResult]]:
    """Both floods on one hovering vehicle; the results once it has stopped."""
    # paced at 20×: a flood lasts seconds of wall time, and at "max" the sim time it spans
    # (and what the battery has left at its end) would depend on how fast the machine is
    with HoverRig(speedup="20", seed=0) as rig:
        rig.flood(fuzz_args(20_000, seed=6))
        rig.flood(request_flood_args(REQUEST_RATE_HZ, REQUEST_S))
        yield rig.finish()


def test_fuzz_flood_at_full_rate_the_hover_holds(floods: list[FloodResult]) -> None:
    fuzz = floods[0]
    assert fuzz.flood["sent"] == 20_000
    assert fuzz.max_height_err_m <= HEIGHT_LIMIT_M, fuzz
    assert fuzz.max_tilt_deg <= TILT_LIMIT_DEG, fuzz
    v = fuzz.vehicle  # the vehicle's ground counters (its -v exit stats)
    assert v["queued"] > 0 and v["served"] > 0


def test_request_flood_the_hover_holds_and_answers_are_capped(floods: list[FloodResult]) -> None:
    req = floods[1]
    assert req.max_height_err_m <= HEIGHT_LIMIT_M, req
    assert req.max_tilt_deg <= TILT_LIMIT_DEG, req
    # the caps run on the faster of wall and vehicle time: over the flood, its settle (0.5 s)
    # and the flood's window on the vehicle clock, whichever is longer
    wall_s = max(req.flood["wall_s"] + 1.0, req.window_s + 1.0)
    # a flood it was (the flooder runs niced beside the vehicle: how much of its 5 000/s it
    # gets out depends on the machine, so only a floor that a loaded CI still clears)
    assert req.flood["sent"] >= REQUEST_RATE_HZ * REQUEST_S * 0.1
    values = req.flood.get("PARAM_VALUE", 0.0)
    assert 0 < values <= PARAM_VALUES_BURST + PARAM_VALUES_PER_S * wall_s, req.flood
    assert req.flood.get("downloads", 0.0) >= 1  # not restarted: a download completes
    versions = req.flood.get("AUTOPILOT_VERSION", 0.0)
    assert 0 < versions <= QUERIES_BURST + QUERIES_PER_S * wall_s, req.flood
    assert req.vehicle["param_list_repeats"] > 0  # the flooder's repeats did not restart it

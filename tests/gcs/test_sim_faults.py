"""``:sim radio|gps|battery``: what the GCS sends for our SITL's faults (the failsafes' causes)
and the result line echoing what was asked (the fed app: no network, the vehicle's ACK fed by
hand)."""

from __future__ import annotations

from protocol.hil import CMD_SIM_BATTERY, CMD_SIM_GPS, CMD_SIM_RC
from tests.gcs.fed_app import fed_app
from tests.gcs.test_texts import ack, feed, message, run


def test_sim_faults_send_the_sim_commands_and_echo_them() -> None:
    app = fed_app()
    sent: list[tuple[int, tuple[float, ...]]] = []
    command = app.link.command

    def spy(cmd: int, *params: float, **kw: str) -> bool:
        sent.append((cmd, params))
        return command(cmd, *params, **kw)

    app.link.command = spy  # type: ignore[method-assign]

    async def body(pilot) -> None:  # type: ignore[no-untyped-def]
        app.runner.run_line("sim battery 4")
        feed(app, ack(CMD_SIM_BATTERY, 0), dt_s=0.05)
        assert message(app) == "sim battery: ACCEPTED — the pack reads 4 V low"
        app.runner.run_line("sim radio off")
        feed(app, ack(CMD_SIM_RC, 0), dt_s=0.05)
        assert message(app) == "sim radio: ACCEPTED — radio off"
        app.runner.run_line("sim gps off")
        feed(app, ack(CMD_SIM_GPS, 2), dt_s=0.05)
        assert message(app).startswith("sim gps: DENIED")  # no sim attached, say

    run(app, body)
    assert sent == [(CMD_SIM_BATTERY, (4.0,)), (CMD_SIM_RC, (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)),
                    (CMD_SIM_GPS, (1.0,))]  # fmt: skip

"""The app's side of the keyboard sticks and of leaving the vehicle alone: the throttle model
followed from the vehicle's mode (:mod:`gcs.sticks`), the landed auto-disarm countdown
(:mod:`protocol.ground.auto_disarm`), and the questions ``x`` and ``q`` ask in the air
(:mod:`gcs.handback`). Ticked from the app's timers; reads the link's state under its lock."""

from __future__ import annotations

from typing import TYPE_CHECKING

from gcs.confirm import ConfirmScreen
from gcs.handback import ReceiverWatch, handback_question, quit_question, successor
from gcs.sticks import throttle_is_climb_rate
from protocol.ground import auto_disarm as ad
from protocol.ground.mode_tables import MULTIROTOR_TYPES
from protocol.ground.state import VehicleView

if TYPE_CHECKING:
    from gcs.app import GcsApp

PARAMS_USED = ("DISARM_DELAY", "COM_DISARM_LAND", "PILOT_THR_DZ", "PILOT_THR_BHV",
               "FS_THR_ENABLE", "FS_RC_ENABLE")  # fmt: skip


class StickControl:
    def __init__(self, app: GcsApp) -> None:
        self.app = app
        self.receiver = ReceiverWatch()
        self.countdown = ad.AutoDisarmCountdown()
        self.stops_vehicle_on_quit = False  # quadpilot sitl: quitting ends the simulation

    def _vehicle(self) -> VehicleView | None:
        return self.app.link.state.vehicle

    def _values(self) -> dict[str, float]:
        """The vehicle's parameters this needs, those it has reported (call with the lock)."""
        got = {n: self.app.params.get(n) for n in PARAMS_USED}
        return {n: p.value for n, p in got.items() if p is not None}

    # ---- every tick ----------------------------------------------------------------------
    def tick(self, now_s: float) -> None:
        """Follow the vehicle: the throttle model, what its receiver does, the countdown."""
        app = self.app
        sticks = app.sticks
        with app.link.lock:
            v = self._vehicle()
            if v is None:
                self.countdown.update(False, 0.0, "", now_s)
                return
            climb = throttle_is_climb_rate(v.autopilot, v.custom_mode, v.mode_name,
                                           v.mav_type in MULTIROTOR_TYPES)  # fmt: skip
            sticks.set_model(climb, v.armed and v.in_air)
            self.receiver.observe(v, sticks.active)
            values = self._values()
            delay, source = ad.delay_s(values, v.autopilot)
            ours = v.is_quadpilot
            thr_us = float(v.rc_pwm_us[2]) if len(v.rc_pwm_us) >= 3 and v.rc_pwm_us[2] else (
                1000.0 + 1000.0 * sticks.throttle(now_s) if sticks.active else float("nan"))  # fmt: skip
            low = ad.throttle_low(thr_us, climb, ad.dead_band_us(values, ours))
            landed = v.landed_state == ad.MAV_LANDED_STATE_ON_GROUND
            self.countdown.update(landed and v.armed and low, delay, source, now_s)

    def auto_disarm_left_s(self, now_s: float) -> float | None:
        return self.countdown.left_s(now_s)

    # ---- x ---------------------------------------------------------------------------------
    def release(self) -> None:
        """``x``: hand the sticks back; in the air only after a yes, saying who flies then."""
        app = self.app
        if isinstance(app.screen, ConfirmScreen):
            return  # one question at a time
        with app.link.lock:
            v = self._vehicle()
            flying = v is not None and v.armed and v.in_air
            values = self._values()
            climb = self.app.sticks.climb_rate
            question = handback_question(self.receiver, values, climb)
            receiver, who = successor(self.receiver, values, climb)
        if not app.sticks.active:
            app.say("the sticks are not active (any stick key takes them)")
            return

        def answer(yes: bool | None) -> None:
            if not yes:
                app.say("the GCS keeps the sticks")
                return
            app.release_sticks_now()
            app.say("sticks released: " + who, ok=receiver)

        if flying:
            app.push_screen(ConfirmScreen(*question), answer)
        else:
            answer(True)

    # ---- q ---------------------------------------------------------------------------------
    def quit(self) -> None:
        """``q`` / ``:quit``: at once, unless the vehicle is armed in the air: then ask."""
        app = self.app
        if isinstance(app.screen, ConfirmScreen):
            return  # one question at a time
        with app.link.lock:
            v = self._vehicle()
            flying = v is not None and v.armed and v.in_air and not app.link.read_only  # a replay
            question = quit_question(app.sticks.active, self.receiver, self._values(),
                                     self.stops_vehicle_on_quit, app.sticks.climb_rate)  # fmt: skip
        if not flying:
            app.exit()
            return

        def answer(yes: bool | None) -> None:
            if yes:
                app.exit()
            else:
                app.say("quit cancelled")

        app.push_screen(ConfirmScreen(*question), answer)

import math

import pytest

from protocol.hil import (
    FIELDS_ALL,
    SensorFrame,
    hil_sensor_to_sensor_frame,
    motor_commands_from_pwm,
    sensor_frame_to_hil_sensor,
)
from protocol.link import open_link


@pytest.fixture
def mav():
    link = open_link("udpout:127.0.0.1:9")  # never sent to: pack/decode only
    yield link.mav
    link.close()


def test_hil_sensor_round_trip_is_float32_exact(mav):
    f = SensorFrame(
        time_us=123_456_789,
        accel_x_mps2=0.1,
        accel_y_mps2=-0.2,
        accel_z_mps2=-9.7,
        gyro_x_rps=0.01,
        gyro_y_rps=-0.02,
        gyro_z_rps=0.5,
        mag_x_gauss=0.2,
        mag_y_gauss=0.0,
        mag_z_gauss=0.4,
        abs_pressure_hpa=1001.5,
        pressure_alt_m=12.25,
        temperature_c=15.0,
        fields_updated=FIELDS_ALL,
    )
    wire = sensor_frame_to_hil_sensor(mav, f).pack(mav)
    msg = mav.decode(bytearray(wire))
    assert msg.get_type() == "HIL_SENSOR"
    back = hil_sensor_to_sensor_frame(msg, 16.1, 9.5)
    assert back.time_us == f.time_us and back.fields_updated == FIELDS_ALL
    assert (back.battery_voltage_v, back.battery_current_a) == (16.1, 9.5)
    for name in (
        "accel_x_mps2",
        "accel_z_mps2",
        "gyro_z_rps",
        "abs_pressure_hpa",
        "pressure_alt_m",
    ):
        assert math.isclose(getattr(back, name), getattr(f, name), rel_tol=1e-6), name


def test_motor_commands_contract():
    c = motor_commands_from_pwm((1100.0, 1500.0, 1900.0, 1300.0))
    assert len(c) == 16 and c[:4] == [0.0, 0.5, 1.0, 0.25] and c[4:] == [0.0] * 12


@pytest.mark.parametrize("bad", ["", "   ", "/dev/ttyUSB0,fast"])
def test_bad_connection_strings_are_clear_errors(bad):
    with pytest.raises(ValueError):
        open_link(bad)

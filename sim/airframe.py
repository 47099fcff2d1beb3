"""DJI Flame Wheel F450 in "X" configuration: mass, inertia, geometry, drag.

Documented choices (the paper gives the frame, motors and a design weight, not the rest):

- **Mass.** The paper's "design weight without load" (980 g on 4S) is read as *without battery*:
  frame, 4 × DJI 2212 920 KV, ESCs, props and electronics = 0.980 kg. The pack is added on top
  (:func:`sim.battery.pack_mass_kg`: 0.250 kg for 2200 mAh, 0.430 kg for 4000 mAh).
- **Inertia** by the paper's ideal model (Eq. 16–17): four point-mass motors ``m`` = 0.07 kg
  (motor + ESC + prop) at arm length ``l`` = 0.225 m (450 mm diagonal), everything else a dense
  central sphere of mass ``M`` and radius ``R`` = 0.09 m:
  ``Jx = Jy = 2MR²/5 + 2ml²``, ``Jz = 2MR²/5 + 4ml²``.
- **Motors** (ArduCopter numbering, body FRD: x forward, y right, z down), arms at 45°:
  M1 front-right (+,+) CCW, M2 rear-left (−,−) CCW, M3 front-left (+,−) CW, M4 rear-right (−,+) CW.
  A CCW prop (seen from above) pushes the body +z (nose right, positive yaw) when it speeds up and
  its angular momentum points −z (up); CW the opposite.
- **Drag**: quadratic on the air-relative velocity, ``C_d·A`` 0.02 m² horizontally, 0.05 m²
  vertically (props and arms face the flow), air density 1.225 kg/m³, centre of pressure 0.03 m
  above the centre of mass (a wind gust tilts the vehicle slightly away from the wind).
- **Rotor drag**: the rotors' linear drag on in-plane air velocity (blade flapping and induced
  drag; Martin & Salaün 2010, "The true role of accelerometer feedback in quadrotor control"),
  0.35 N per m/s at hover thrust, ∝ rotor speed (√thrust): m/c ≈ 3.5 s. Without it a hovering
  multirotor's accelerometer would carry no tilt information at all.
- **Rotor inertia** (prop + motor bell) 3e-5 kg·m² for the gyroscopic and spin-up terms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim import battery

DRY_MASS_KG = 0.980
MOTOR_POINT_MASS_KG = 0.07
ARM_LENGTH_M = 0.225
BODY_RADIUS_M = 0.09

#: ArduCopter X order: M1 front-right, M2 rear-left, M3 front-left, M4 rear-right.
MOTOR_DIRECTIONS_XY: tuple[tuple[float, float], ...] = ((1, 1), (-1, -1), (1, -1), (-1, 1))
#: Spin seen from above (True = counter-clockwise).
MOTOR_CCW: tuple[bool, ...] = (True, True, False, False)


@dataclass(frozen=True)
class Airframe:
    """Rigid-body and aerodynamic data of one vehicle (SI units, body FRD)."""

    name: str
    mass_kg: float
    dry_mass_kg: float
    battery_mass_kg: float
    battery_mah: float
    motor_mass_kg: float
    body_mass_kg: float
    body_radius_m: float
    arm_length_m: float
    jx_kgm2: float
    jy_kgm2: float
    jz_kgm2: float
    #: (x, y) of each rotor in body FRD, m, ArduCopter order.
    motor_positions_m: tuple[tuple[float, float], ...]
    #: True for a counter-clockwise prop (seen from above).
    motor_ccw: tuple[bool, ...]
    drag_area_horizontal_m2: float = 0.02
    drag_area_vertical_m2: float = 0.05
    air_density_kgpm3: float = 1.225
    #: Centre of pressure above the centre of mass, m (positive = up, i.e. at body z = −h).
    cop_height_m: float = 0.03
    #: Rotor drag (blade flapping + induced drag) at hover thrust: N per m/s of in-plane air
    #: velocity, scaled with the rotor speed. What makes an accelerometer see tilt in flight.
    rotor_drag_nspm: float = 0.35
    #: Prop + motor bell inertia about the shaft, kg·m².
    rotor_inertia_kgm2: float = 3e-5

    # The paper's spelling (Eq. 16–17), as aliases of the fields.
    @property
    def Jx_kgm2(self) -> float:
        return self.jx_kgm2

    @property
    def Jy_kgm2(self) -> float:
        return self.jy_kgm2

    @property
    def Jz_kgm2(self) -> float:
        return self.jz_kgm2

    @property
    def weight_n(self) -> float:
        return self.mass_kg * 9.80665

    def yaw_sign(self, motor: int) -> float:
        """+1 if speeding ``motor`` up yaws the body positive (nose right): the CCW props."""
        return 1.0 if self.motor_ccw[motor] else -1.0


def inertia_kgm2(
    body_mass_kg: float, body_radius_m: float, motor_mass_kg: float, arm_length_m: float
) -> tuple[float, float, float]:
    """Paper Eq. 16–17: (Jx, Jy, Jz) of a sphere plus four point masses, kg·m²."""
    sphere = 2.0 * body_mass_kg * body_radius_m**2 / 5.0
    arm = motor_mass_kg * arm_length_m**2
    return sphere + 2.0 * arm, sphere + 2.0 * arm, sphere + 4.0 * arm


def f450(battery_mah: float = 2200.0) -> Airframe:
    """The F450 quad with a 4S pack of ``battery_mah``."""
    if not battery_mah > 0.0:
        raise ValueError(f"battery_mah must be > 0, got {battery_mah}")
    pack_kg = battery.pack_mass_kg(battery_mah)
    mass = DRY_MASS_KG + pack_kg
    body = mass - 4.0 * MOTOR_POINT_MASS_KG
    jx, jy, jz = inertia_kgm2(body, BODY_RADIUS_M, MOTOR_POINT_MASS_KG, ARM_LENGTH_M)
    d = ARM_LENGTH_M / math.sqrt(2.0)
    positions = tuple((sx * d, sy * d) for sx, sy in MOTOR_DIRECTIONS_XY)
    return Airframe(
        name=f"F450 X, 4S {battery_mah:g} mAh",
        mass_kg=mass,
        dry_mass_kg=DRY_MASS_KG,
        battery_mass_kg=pack_kg,
        battery_mah=float(battery_mah),
        motor_mass_kg=MOTOR_POINT_MASS_KG,
        body_mass_kg=body,
        body_radius_m=BODY_RADIUS_M,
        arm_length_m=ARM_LENGTH_M,
        jx_kgm2=jx,
        jy_kgm2=jy,
        jz_kgm2=jz,
        motor_positions_m=positions,
        motor_ccw=MOTOR_CCW,
    )

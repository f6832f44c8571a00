r"""Real sensors: datasheet grades of IMUs and aiding, converted to the Scenario's fields.

The conversions, stated once
----------------------------
A grade keeps its figures in the units its datasheet uses; :meth:`SensorGrade.fields` turns
them into the lab's continuous densities (:class:`~inscore.Scenario`: ``a_m = a + b1 + w1``,
``omega_m = omega + b2 + w3``, ``b' = -b/T + w``):

* white noise: ``q_white = ND^2`` with ``ND`` the noise density in SI per root hertz, so
  ``q1 = ND_a^2`` (ND_a in m/s^2/sqrt(Hz), q1 in m^2/s^3) and ``q3 = ND_g^2`` (ND_g in
  rad/s/sqrt(Hz), q3 in rad^2/s). A sample at interval ``h`` then has variance ``q/h`` and the
  Allan deviation of the white part is ``sqrt(q / tau)``: ``ND`` *is* the ADEV at tau = 1 s.
* bias: first-order Gauss-Markov with stationary sigma ``sigma`` (SI: m/s^2, rad/s) and
  correlation time ``T`` (s): ``q_bias = 2 sigma^2 / T`` (q2 in m^2/s^5, q4 in rad^2/s^3),
  ``T1, T2 = T``; its stationary variance is ``q T / 2 = sigma^2``.

Datasheet units and their SI values:

* velocity random walk ``VRW`` in m/s/sqrt(h): ``ND_a = VRW / 60`` (sqrt(3600 s) = 60);
* accelerometer noise density in ug/sqrt(Hz): ``ND_a = value * 1e-6 * g0``, g0 = 9.80665 m/s^2;
* angle random walk ``ARW`` in deg/sqrt(h): ``ND_g = ARW * (pi/180) / 60``;
* gyro noise density in deg/s/sqrt(Hz): ``ND_g = value * pi/180``;
* accelerometer bias in ug: ``sigma = value * 1e-6 * g0``; gyro bias in deg/h:
  ``sigma = value * (pi/180) / 3600``.

The datasheet's "in-run bias stability" (the flat bottom of its Allan curve) is taken as the
Gauss-Markov sigma, as gnss-ins-sim (``imu_model.py``, ``b_drift``) and NavToolkit
(``ImuModel.accel_bias_sigma``) do. The Allan curve of such a bias peaks at about
``0.62 sigma`` near ``tau = 1.9 T`` (:mod:`inscore.sensors.allan`), below the datasheet figure.

Aiding: a sensor that gives a position (or angle) with standard deviation ``sigma`` every
``aid_interval`` seconds has ``r = sigma^2 * aid_interval`` (r1 in m^2 s, r2 in rad^2 s), since
the filter's measurement variance is ``Rd = R / aid_interval``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..model.errors import InscoreValueError
from ..model.scenario import Scenario, snap_aid_interval

__all__ = ["AIDING_GRADES", "G0", "SENSOR_GRADES", "AidingGrade", "DatasheetFigures", "SensorGrade",
           "aiding_grade", "datasheet_figures", "sensor_grade"]

#: Standard gravity (m/s^2) for the ug conversions.
G0 = 9.80665
_DEG = math.pi / 180.0


@dataclass(frozen=True)
class SensorGrade:
    """One IMU, in its datasheet's units. Give the accelerometer's white noise as ``accel_vrw``
    (m/s/sqrt(h)) or ``accel_nd`` (ug/sqrt(Hz)), and the gyro's as ``gyro_arw`` (deg/sqrt(h))
    or ``gyro_nd`` (deg/s/sqrt(Hz)); exactly one of each pair.

    Attributes
    ----------
    name : the key (URL value, ``--sensor NAME``).
    label : one line for a select.
    accel_vrw, accel_nd : accelerometer white noise (m/s/sqrt(h) or ug/sqrt(Hz)).
    accel_bias : accelerometer bias (in-run) stability, taken as the Gauss-Markov sigma (ug).
    accel_T : its correlation time (s).
    gyro_arw, gyro_nd : gyro white noise (deg/sqrt(h) or deg/s/sqrt(Hz)).
    gyro_bias : gyro bias stability, taken as the Gauss-Markov sigma (deg/h).
    gyro_T : its correlation time (s).
    source : part, document and revision the figures come from.
    assumptions : what the source does not give and was assumed.
    """

    name: str
    label: str
    accel_bias: float
    accel_T: float
    gyro_bias: float
    gyro_T: float
    source: str
    assumptions: tuple[str, ...] = ()
    accel_vrw: float | None = None
    accel_nd: float | None = None
    gyro_arw: float | None = None
    gyro_nd: float | None = None

    def __post_init__(self) -> None:
        for a, b in (("accel_vrw", "accel_nd"), ("gyro_arw", "gyro_nd")):
            if (getattr(self, a) is None) == (getattr(self, b) is None):
                raise InscoreValueError(f"grade {self.name!r}: give exactly one of {a} and {b}.", a)

    # --- SI values --------------------------------------------------------------------
    @property
    def accel_nd_si(self) -> float:
        """Accelerometer white-noise density (m/s^2/sqrt(Hz)) = its ADEV at tau = 1 s."""
        if self.accel_vrw is not None:
            return self.accel_vrw / 60.0
        assert self.accel_nd is not None  # exactly one of the two (__post_init__)
        return self.accel_nd * 1e-6 * G0

    @property
    def gyro_nd_si(self) -> float:
        """Gyro white-noise density (rad/s/sqrt(Hz)) = its ADEV at tau = 1 s."""
        if self.gyro_arw is not None:
            return self.gyro_arw * _DEG / 60.0
        assert self.gyro_nd is not None  # exactly one of the two (__post_init__)
        return self.gyro_nd * _DEG

    @property
    def accel_bias_si(self) -> float:
        """Accelerometer bias sigma (m/s^2)."""
        return self.accel_bias * 1e-6 * G0

    @property
    def gyro_bias_si(self) -> float:
        """Gyro bias sigma (rad/s)."""
        return self.gyro_bias * _DEG / 3600.0

    def fields(self) -> dict[str, float]:
        """The Scenario fields ``q1..q4, T1, T2`` (module docstring's formulas), so that
        ``Scenario().replace(**grade.fields())`` is this IMU in the lab."""
        return {"q1": self.accel_nd_si ** 2,
                "q2": 2.0 * self.accel_bias_si ** 2 / self.accel_T,
                "q3": self.gyro_nd_si ** 2,
                "q4": 2.0 * self.gyro_bias_si ** 2 / self.gyro_T,
                "T1": float(self.accel_T), "T2": float(self.gyro_T)}

    def scenario(self, base: Scenario | None = None, **changes: Any) -> Scenario:
        """``base`` (default the lab's) with this grade's fields and ``changes`` applied."""
        return (base or Scenario()).replace(**{**self.fields(), **changes})

    def describe(self) -> str:
        """The figures as a datasheet states them, one line."""
        acc = (f"VRW {self.accel_vrw:g} m/s/√h" if self.accel_vrw is not None
               else f"noise {self.accel_nd:g} µg/√Hz")
        gyr = (f"ARW {self.gyro_arw:g} °/√h" if self.gyro_arw is not None
               else f"noise {self.gyro_nd:g} °/s/√Hz")
        return (f"accel {acc}, bias {self.accel_bias:g} µg, T1 {self.accel_T:g} s; "
                f"gyro {gyr}, bias {self.gyro_bias:g} °/h, T2 {self.gyro_T:g} s")


_GIS = ("gnss-ins-sim (Aceinna), gnss_ins_sim/sim/imu_model.py, commit 966ff27 (2024-11-27): "
        "{} preset")
_GIS_T = "correlation time 100 s is gnss-ins-sim's b_corr for every preset"

_GRADES = (
    SensorGrade(
        "lab", "the lab's defaults (noise dominant)",
        accel_vrw=0.1 * 60, accel_bias=0.2 / G0 * 1e6, accel_T=0.5,
        gyro_arw=0.05 / _DEG * 60, gyro_bias=0.1 / _DEG * 3600, gyro_T=0.2,
        source="inscore's lab defaults (q1 = 0.01, q2 = 0.16, q3 = 0.0025, q4 = 0.1, T1 = 0.5 s, "
               "T2 = 0.2 s), written in datasheet units",
        assumptions=("not a real part: chosen so the report's figures 4-5 look right",)),
    SensorGrade(
        "consumer", "consumer MEMS (phone-class, ICM-42688-P)",
        accel_nd=70.0, accel_bias=50.0, accel_T=100.0,
        gyro_nd=0.0028, gyro_bias=10.0, gyro_T=100.0,
        source="TDK InvenSense ICM-42688-P datasheet, DS-000347 rev. 1.7: gyro noise 2.8 mdps/√Hz, "
               "accel noise 70 µg/√Hz",
        assumptions=("the datasheet gives no in-run bias stability: 10 °/h and 50 µg assumed "
                     "(order of magnitude of consumer MEMS)", "correlation times 100 s assumed")),
    SensorGrade(
        "consumer-mpu6050", "consumer MEMS (MPU-6050)",
        accel_nd=400.0, accel_bias=100.0, accel_T=100.0,
        gyro_nd=0.005, gyro_bias=20.0, gyro_T=100.0,
        source="InvenSense MPU-6000/MPU-6050 product specification PS-MPU-6000A-00 rev. 3.4: "
               "gyro rate noise density 0.005 °/s/√Hz, accel noise PSD 400 µg/√Hz",
        assumptions=("the datasheet gives no in-run bias stability: 20 °/h and 100 µg assumed",
                     "correlation times 100 s assumed")),
    SensorGrade(
        "industrial", "industrial MEMS (ADIS16465-1)",
        accel_vrw=0.012, accel_bias=3.6, accel_T=1000.0,
        gyro_arw=0.15, gyro_bias=2.0, gyro_T=1000.0,
        source="Analog Devices ADIS16465 data sheet (rev. C), features and Table 1: ADIS16465-1 "
               "2 °/h in-run bias stability, 0.15 °/√h ARW; accelerometer 3.6 µg in-run bias "
               "stability, VRW 0.012 m/s/√h",
        assumptions=("the VRW figure is from Table 1 as recalled, not re-read from the document "
                     "here; check it against the data sheet", "correlation times 1000 s assumed")),
    SensorGrade(
        "tactical", "tactical MEMS (STIM300, 10 g)",
        accel_vrw=0.06, accel_bias=50.0, accel_T=3600.0,
        gyro_arw=0.15, gyro_bias=0.5, gyro_T=3600.0,
        source="Safran Sensonor STIM300 datasheet TS1524 rev. 9, as quoted by NavToolkit "
               "(navtk::filtering::stim300_model): ARW 0.15 °/√h, gyro bias instability 0.5 °/h, "
               "accel (10 g) VRW 0.06 m/s/√h, bias instability 0.05 mg",
        assumptions=("correlation times 3600 s, as NavToolkit assumes",)),
    SensorGrade(
        "tactical-hg1700", "tactical (Honeywell HG1700)",
        accel_vrw=0.065 * 0.3048, accel_bias=1000.0, accel_T=3600.0,
        gyro_arw=0.125, gyro_bias=1.0, gyro_T=3600.0,
        source="Honeywell HG1700 brochure N61-1619-000-001, as quoted by NavToolkit "
               "(navtk::filtering::hg1700_model): ARW 0.125 °/√h, gyro bias 1 °/h, "
               "VRW 0.065 ft/s/√h, accel bias 1 mg",
        assumptions=("correlation times 3600 s, as NavToolkit assumes",)),
    SensorGrade(
        "navigation", "navigation grade (Honeywell HG9900)",
        accel_nd=5.0, accel_bias=25.0, accel_T=3600.0,
        gyro_arw=0.002, gyro_bias=0.0035, gyro_T=3600.0,
        source="Honeywell HG9900 brochure N61-1638-000-000, as quoted by NavToolkit "
               "(navtk::filtering::hg9900_model): ARW 0.002 °/√h, gyro bias 0.0035 °/h, "
               "accel bias 25 µg",
        assumptions=("the brochure lists no accelerometer noise (NavToolkit sets ~0): 5 µg/√Hz "
                     "assumed", "correlation times 3600 s, as NavToolkit assumes")),
    SensorGrade(
        "gis-low", "gnss-ins-sim low-accuracy",
        accel_vrw=0.05, accel_bias=2.0e-4 / G0 * 1e6, accel_T=100.0,
        gyro_arw=0.75, gyro_bias=10.0, gyro_T=100.0,
        source=_GIS.format("low-accuracy (from the Memsic AHRS380 datasheet): arw 0.75 °/√h, "
                           "b_drift 10 °/h, vrw 0.05 m/s/√h, b_drift 2e-4 m/s^2"),
        assumptions=(_GIS_T,)),
    SensorGrade(
        "gis-mid", "gnss-ins-sim mid-accuracy",
        accel_vrw=0.03, accel_bias=5.0e-5 / G0 * 1e6, accel_T=100.0,
        gyro_arw=0.25, gyro_bias=3.5, gyro_T=100.0,
        source=_GIS.format("mid-accuracy (partly from the IMU381): arw 0.25 °/√h, b_drift 3.5 °/h, "
                           "vrw 0.03 m/s/√h, b_drift 5e-5 m/s^2"),
        assumptions=(_GIS_T,)),
    SensorGrade(
        "gis-high", "gnss-ins-sim high-accuracy",
        accel_vrw=2.5e-5, accel_bias=3.6e-6 / G0 * 1e6, accel_T=100.0,
        gyro_arw=2.0e-3, gyro_bias=0.1, gyro_T=100.0,
        source=_GIS.format("high-accuracy (partly from the HG9900): arw 2e-3 °/√h, b_drift 0.1 °/h, "
                           "vrw 2.5e-5 m/s/√h, b_drift 3.6e-6 m/s^2"),
        assumptions=(_GIS_T, "its accelerometer bias already dominates the Allan curve at "
                             "tau = 1 s: read the VRW from the -1/2 line, not the curve")),
)

#: Every IMU grade by name, in order of accuracy groups (lab first).
SENSOR_GRADES: dict[str, SensorGrade] = {g.name: g for g in _GRADES}


@dataclass(frozen=True)
class AidingGrade:
    """An aiding sensor: its rate and the standard deviation of one measurement.

    Attributes
    ----------
    name, label : key and one line for a select.
    rate : measurements per second (Hz); ``aid_interval = 1 / rate``.
    position_sigma : one position measurement's standard deviation (m).
    angle_sigma : one angle (heading) measurement's standard deviation (deg).
    source : where the figures come from.
    """

    name: str
    label: str
    rate: float
    position_sigma: float
    angle_sigma: float
    source: str

    @property
    def aid_interval(self) -> float:
        """Time between measurements (s)."""
        return 1.0 / self.rate

    def fields(self, h: float | None = None) -> dict[str, float]:
        """``aid_interval, r1, r2`` with ``r = sigma^2 * aid_interval`` (module docstring).

        ``h`` (s), if given, rounds ``aid_interval`` to a whole multiple of it, as the Scenario
        requires, and ``r`` follows the rounded interval (same sigma per measurement).
        """
        dt = self.aid_interval if h is None else snap_aid_interval(h, self.aid_interval)
        return {"aid_interval": dt, "r1": self.position_sigma ** 2 * dt,
                "r2": (self.angle_sigma * _DEG) ** 2 * dt}


_AIDING = (
    AidingGrade("lab", "the lab's aiding (10 Hz, 0.1 m, 1.15°)", 10.0, 0.1, 0.02 / _DEG,
                "inscore's lab defaults: aid_interval 0.1 s, r1 = 0.001 m^2 s, r2 = 4e-5 rad^2 s"),
    AidingGrade("gnss", "standalone GNSS (1 Hz, 2 m) + compass (2°)", 1.0, 2.0, 2.0,
                "typical single-frequency code GNSS, ~2 m horizontal 1-sigma; the angle from a "
                "magnetometer compass"),
    AidingGrade("rtk", "RTK GNSS (10 Hz, 2 cm) + dual-antenna heading (0.2°)", 10.0, 0.02, 0.2,
                "typical RTK fixed solution, ~1 cm + 1 ppm (2 cm at a few km); heading from two "
                "antennas ~1 m apart"),
    AidingGrade("compass", "magnetometer heading (10 Hz, 1°), position 10 m", 10.0, 10.0, 1.0,
                "a magnetometer compass after calibration, ~1° heading 1-sigma; position poorly "
                "known"),
)

#: Every aiding grade by name.
AIDING_GRADES: dict[str, AidingGrade] = {g.name: g for g in _AIDING}


def _lookup(table: dict, name: str, what: str):
    try:
        return table[name]
    except (KeyError, TypeError):
        raise InscoreValueError(f"{what} = {name!r} is not allowed: choose one of "
                                f"{', '.join(table)}.", what) from None


def sensor_grade(name: str) -> SensorGrade:
    """The IMU grade ``name`` (:data:`SENSOR_GRADES`); an unknown name raises
    :class:`~inscore.InscoreValueError` listing the names."""
    return _lookup(SENSOR_GRADES, name, "sensor")


def aiding_grade(name: str) -> AidingGrade:
    """The aiding grade ``name`` (:data:`AIDING_GRADES`)."""
    return _lookup(AIDING_GRADES, name, "aiding")


@dataclass(frozen=True)
class DatasheetFigures:
    """A scenario's IMU in datasheet units (the inverse of :meth:`SensorGrade.fields`)."""

    vrw: float
    """Accelerometer velocity random walk (m/s/sqrt(h)) = 60 sqrt(q1)."""
    accel_nd: float
    """Accelerometer noise density (ug/sqrt(Hz)) = sqrt(q1) / g0 * 1e6."""
    arw: float
    """Gyro angle random walk (deg/sqrt(h)) = 60 sqrt(q3) * 180/pi."""
    gyro_nd: float
    """Gyro noise density (deg/s/sqrt(Hz)) = sqrt(q3) * 180/pi."""
    accel_bias: float
    """Accelerometer bias sigma (ug) = sqrt(q2 T1 / 2) / g0 * 1e6."""
    gyro_bias: float
    """Gyro bias sigma (deg/h) = sqrt(q4 T2 / 2) * 180/pi * 3600."""

    def side_texts(self) -> dict[str, str]:
        """One short text per noise field (``q1..q4``) for the side of its control."""
        return {"q1": f"VRW {self.vrw:.3g} m/s/√h ({self.accel_nd:.3g} µg/√Hz)",
                "q2": f"bias σ {self.accel_bias:.3g} µg",
                "q3": f"ARW {self.arw:.3g} °/√h ({self.gyro_nd:.3g} °/s/√Hz)",
                "q4": f"bias σ {self.gyro_bias:.3g} °/h"}


def datasheet_figures(q1: float, q2: float, q3: float, q4: float, T1: float,
                      T2: float) -> DatasheetFigures:
    """The IMU of a scenario's ``q1..q4, T1, T2`` in datasheet units (module docstring).

    Parameters
    ----------
    q1, q2, q3, q4 : float
        Densities in the Scenario's units (m^2/s^3, m^2/s^5, rad^2/s, rad^2/s^3).
    T1, T2 : float
        Correlation times (s).

    Returns
    -------
    DatasheetFigures
    """
    nd_a, nd_g = math.sqrt(q1), math.sqrt(q3)
    return DatasheetFigures(vrw=60.0 * nd_a, accel_nd=nd_a / G0 * 1e6, arw=60.0 * nd_g / _DEG,
                            gyro_nd=nd_g / _DEG, accel_bias=math.sqrt(q2 * T1 / 2) / G0 * 1e6,
                            gyro_bias=math.sqrt(q4 * T2 / 2) / _DEG * 3600.0)

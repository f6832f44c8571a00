"""Real sensors: datasheet grades of IMUs and aiding converted to the scenario's fields, the
Allan deviation of a still IMU (simulated, closed form and read the IEEE way), reading a
recorded IMU file, and fitting white noise plus a Gauss-Markov bias to its Allan curve.

It owns the conversions between datasheet units and the lab's densities and everything about
Allan curves; it must not run filters or metrics (it only builds :class:`~inscore.Scenario`
values and simulates still sensors with the model's own recursion), nor print or parse flags
(``inscore sensors``, ``allan`` and ``fit-sensor`` are :mod:`inscore.cli.sensors`).
"""

from .allan import (
    GM_PEAK_RATIO,
    GM_PEAK_TAU,
    AllanCurve,
    AllanResult,
    IEEEReadings,
    adev_closed_form,
    allan_deviation,
    allan_of_series,
    bias_instability_region,
    ieee_readings,
    read_white_noise,
    still_error,
    still_errors,
)
from .fit import FitParam, SensorFit, fit_allan, fit_recording, fit_text
from .grades import (
    AIDING_GRADES,
    G0,
    SENSOR_GRADES,
    AidingGrade,
    DatasheetFigures,
    SensorGrade,
    aiding_grade,
    datasheet_figures,
    sensor_grade,
)
from .recording import AXES, Series, parse_export, parse_recording, read_recording

__all__ = [
    "AIDING_GRADES",
    "AXES",
    "G0",
    "GM_PEAK_RATIO",
    "GM_PEAK_TAU",
    "IEEEReadings",
    "SENSOR_GRADES",
    "AidingGrade",
    "AllanCurve",
    "AllanResult",
    "DatasheetFigures",
    "FitParam",
    "SensorFit",
    "SensorGrade",
    "Series",
    "adev_closed_form",
    "aiding_grade",
    "allan_deviation",
    "allan_of_series",
    "bias_instability_region",
    "datasheet_figures",
    "fit_allan",
    "fit_recording",
    "fit_text",
    "ieee_readings",
    "parse_export",
    "parse_recording",
    "read_recording",
    "read_white_noise",
    "sensor_grade",
    "still_error",
    "still_errors",
]

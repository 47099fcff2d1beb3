"""The vehicle's MAVLink service: the imperative shell around the flight core.

``links`` (endpoints), ``scheduler`` (telemetry timing), ``telemetry`` (message builders),
``pilot`` (RC override / manual control), ``param_server``, ``command_server``, ``ground``
(dispatch) and ``service`` (the loop, ``add_parser`` and ``run`` of ``quadpilot autopilot``).
"""

from autopilot.service.service import add_parser, run

__all__ = ["add_parser", "run"]

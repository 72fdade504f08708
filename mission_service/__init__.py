"""Mission planning service for drone swarms searching a wildfire.

The science lives in :mod:`mission_service.planning` (plain functions, no I/O);
the rest of this package wires it to the command line, HTTP, MAVLink and Zenoh.
"""

__version__ = "0.1.0"

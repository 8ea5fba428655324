"""Firmware in the loop: the twin as the plant of the robot's own firmware, over serial.

Each control period the twin sends the firmware a sensor frame (what its sensors would
read, in the wire format's sample message) and applies the duties of the command frame
that comes back through its actuator chain and motor model (docs/hil.md).

* :mod:`telemetry.hil.protocol`: the frames the twin sends (configuration header, sensor
  frames) and the checks on the commands it receives;
* :mod:`telemetry.hil.link`: the byte links (a firmware started on a new pseudo-terminal,
  a serial port) with every byte both ways journalled;
* :mod:`telemetry.hil.firmware`: the firmware as a controller of the twin's closed loop,
  in lockstep or in real time;
* :mod:`telemetry.hil.runner`: one run, its statistics and its faults.
"""

"""Real robot hands: the ``[robot]`` section of a hand file, robot plugins, safety, the bus emulator, replay.

- `config`: `RobotConfig`, the hand file's ``[robot]`` section (motor ids, zero offsets, gains, safety limits);
- `base`: the `Robot` protocol, `open_robot`, `RobotError` / `BusError`;
- `dynamixel`: ``dynamixel:/dev/ttyUSB0``, X-series motors on Protocol 2.0 via ``dynamixel-sdk``;
- `protocol`: Protocol 2.0 packets, CRC-16, the X-series control table; `emulator`: a bus on a pseudo-terminal;
- `safety`: joint limits, the per-cycle velocity clamp, the current check; `controller`: the bus thread with the
  slow approach and the watchdog; `signals`: torque off on SIGINT/SIGTERM/SIGHUP; `dryrun`: ``--dry-run``;
- `replay`: a demonstration's retargeted trajectory played on the robot; `recording`: what it did, on the
  demonstration's clock, and `with_replay` to join the two files; `mirror`: ``t2r collect --robot``.

This package's ``__init__`` imports nothing: the hand file model (`config`) is read by `t2r_toolkit.hands.spec`.
"""

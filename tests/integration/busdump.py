"""Reads a `primap-bus-dump --decode --timestamps` recording (tools/programs/primap_bus_dump.cpp) for the
closed-loop tests: one Frame per line with the kernel's receive time [ns] (CLOCK_REALTIME, so
only differences between frames mean something) and the decoded fields."""
import re
from dataclasses import dataclass, field

_LINE = re.compile(r"^\((\d+)\.(\d{9})\)(\*?) +\S+ +([0-9A-F]{3}) +\[\d+\] +[0-9A-F ]*?(?:# (.*))?$")
_COMMAND = re.compile(r"command seq (\d+) (ENABLE|SAFE) req 0x([0-9A-F]{2}) dac (-?\d+) (-?\d+) (-?\d+) (-?\d+) (-?\d+) (-?\d+)")
_STATUS = re.compile(r"status amp (\d) state (\d) faults 0x([0-9A-F]{2}) current (-?\d+) seq (\d+) hb (\d+)")
_EMERGENCY = re.compile(r"emergency source (\d+) reason (\d+) faults 0x([0-9A-F]{2}) seq (\d+) repeat (\d+)")


@dataclass
class Frame:
    t_ns: int            # kernel receive time [ns]
    stamped: bool        # False: the listener's read time (no kernel stamp)
    can_id: int
    kind: str            # command | status | emergency | other
    seq: int = -1        # command: its sequence; status: last sequence applied
    enable: bool = False  # command: ENABLE set
    dac: list = field(default_factory=list)  # command: six DAC words
    amp: int = -1        # status: amplifier index 0..5
    state: int = -1      # status: 0 disabled, 1 enabled, 2 faulted
    faults: int = 0      # status/emergency: fault bits


def read(path):
    frames = []
    with open(path) as f:
        for line in f:
            m = _LINE.match(line.rstrip("\n"))
            if not m:
                continue
            fr = Frame(int(m.group(1)) * 1_000_000_000 + int(m.group(2)), m.group(3) != "*", int(m.group(4), 16), "other")
            note = m.group(5) or ""
            if c := _COMMAND.match(note):
                fr.kind, fr.seq, fr.enable = "command", int(c.group(1)), c.group(2) == "ENABLE"
                fr.dac = [int(c.group(i)) for i in range(4, 10)]
            elif s := _STATUS.match(note):
                fr.kind, fr.amp, fr.state, fr.faults, fr.seq = "status", int(s.group(1)), int(s.group(2)), int(s.group(3), 16), int(s.group(5))
            elif e := _EMERGENCY.match(note):
                fr.kind, fr.faults, fr.seq = "emergency", int(e.group(3), 16), int(e.group(4))
            frames.append(fr)
    return frames

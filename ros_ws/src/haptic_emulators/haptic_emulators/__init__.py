"""Wire-level emulators of the real devices (KRC/FRI, Net F/T/RDT, Myrmex serial) over one MuJoCo world."""

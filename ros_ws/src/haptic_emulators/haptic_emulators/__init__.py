"""Wire-level emulators of the real devices (KRC over FRI, Net F/T over RDT, Myrmex over
serial), served from one MuJoCo world."""

"""Board platforms: the Digilent Spartan-3 Starter Board (:mod:`boards.spartan3_starter`), the
paper's board family, with its pins, status LEDs and display and its ISE project; and the
Radiona ULX3S (:mod:`boards.ulx3s`), an ECP5 board built to a bitstream with the open
toolchain."""

"""Pure control laws of the paper: no I/O, no clock, no sockets."""

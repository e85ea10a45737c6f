"""The co-simulation loop and its components: the plant FMU, the law, the recorder, the
loop in C."""

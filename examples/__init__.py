"""Examples of user code: a node kind (lowpass) and a tracking law (proportional), ours."""

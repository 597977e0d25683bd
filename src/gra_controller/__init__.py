"""Reference model (Eqs. 4-5), adaptive reconfigurable control (Eqs. 15-25), SOF and OL."""

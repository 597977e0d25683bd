# The fault in force (or scheduled) on one control surface.

string surface          # 'roa', 'ria' or 're'
string kind             # 'none' when the surface is healthy
uint8 kind_code         # the same kind as the integer code carried in /gra/faults/truth
float64 value           # lip: locked deflection (rad); loe: effectiveness l_i
float64 amplitude       # ofc kinds: amplitude (rad)
float64 frequency       # ofc kinds: frequency (Hz)
float64 effective_time  # simulated time (s) it took or takes effect; 0 for the initial healthy state

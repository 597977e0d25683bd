"""The design layer: the linear state-space model (Eq. 1), its exact discretisation, the healthy
servo, the design plant of Eq. 6 shared by observer and controller, the LQR/Riccati helpers, the
on-disk cache every design goes through (``cache``) and the float helpers of the per-step code
(``scalar``).

numpy and scipy only.  It imports the contract layer and nothing else of this project; the
observer and the controller both build on it and neither imports the other.
"""

"""The model: robot and pad geometry, SO(3), the tactile features, the inverse tactile Jacobian
and P (docs/method.md §1-4, §7). Imports only numpy, numba and Pinocchio: no other layer."""

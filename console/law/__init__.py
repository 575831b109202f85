"""The control law: tactile servo, Cartesian impedance, safety, estimators, hybrid surface
following (docs/method.md §5, §9). Imports only console.model."""

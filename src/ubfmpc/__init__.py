"""ubfmpc — output-feedback MPC under uniform disturbances (Kuklišová Pavelková & Belda, CoDIT 2020)."""

__version__ = "0.1.0"

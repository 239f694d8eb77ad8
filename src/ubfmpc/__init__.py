"""ubfmpc: output-feedback MPC under uniform disturbances.

Reproduces and extends Kuklišová Pavelková & Belda, CoDIT 2020.
"""

__version__ = "0.1.0"

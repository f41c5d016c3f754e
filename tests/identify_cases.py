"""The valve with a known truth that the identification tests recover (shared by them)."""

from __future__ import annotations

import throttlelab as tl

P0 = tl.default_params()
# a valve unlike the default: several lumped values 10-20 % off (Kt = Ke, as in SI units)
TRUTH = P0.with_lumped(
    Jx=P0.Jx * 1.2, kv=P0.kv * 0.8, Kt=P0.Kt * 1.1, Ke=P0.Ke * 1.1, Ra=P0.Ra * 0.85,
    ks=P0.ks * 1.2, T_preload=P0.T_preload * 1.1, T_coulomb=P0.T_coulomb * 0.8, T_static=0.27,
)  # fmt: skip
REALISTIC = {"noise_V": 0.005, "current_noise_A": 0.02}  # 2 mrad angle noise, 12-bit ADC
QUIET = {"noise_V": 0.0, "adc_bits": 0}

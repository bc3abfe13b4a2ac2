"""Test configuration: float64, strict rank promotion and strict dtype promotion everywhere
(STYLE.md, practice 9; diffrax's test conftest does the same)."""

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")

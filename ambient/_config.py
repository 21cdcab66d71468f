import jax

# The paper's checks (linearizations to 1e-12, decay rates) need float64 throughout.
jax.config.update("jax_enable_x64", True)

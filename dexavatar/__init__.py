"""DexAvatar reproducibility kit: body model, anatomy, priors, fitting, evaluation, rendering.

The library backs the notebooks in ``notebooks/``; every notebook step is one call into it.
Heavy or system-dependent parts (rendering through OSMesa, the open-model builder) are imported
lazily, so ``import dexavatar`` works on a minimal install.
"""
__version__ = "0.1.0"

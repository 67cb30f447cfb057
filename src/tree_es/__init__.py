"""tree-es: interpretable binary-tree policies trained with CMA-ES, grown on stagnation."""

from ._kernels import pin_kernels

pin_kernels()  # before anything of the package loads numpy (tree_es._kernels says why)

__version__ = "0.1.0"
